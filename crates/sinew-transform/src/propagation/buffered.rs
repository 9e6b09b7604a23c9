//! The buffered pass, for chunks whose rows interleave: globals computed into a buffer in
//! parallel, then written back in archetype order.

use std::sync::atomic::{AtomicBool, Ordering};

use hecs::{Entity, World};
use rayon::prelude::*;
use sinew_scene::{Affine3x4, GlobalTransform, LocalMatrix, Parent, Transform};

use crate::job::{propagate_with, ToLocalMatrix};

use super::{parent_bits, Pass, TransformPropagation, NO_SLOT, WRITE_BATCH};

impl TransformPropagation {
    /// Whether the entities left out as cyclic still have the same `Parent` (a fix must be
    /// noticed).
    pub(super) fn cyclic_unchanged(&self, world: &mut World) -> bool {
        let view = world.view_mut::<(Option<&Transform>, Option<&LocalMatrix>, Option<&Parent>)>();
        self.cyclic.iter().all(|&(e, p)| {
            matches!(view.get(e), Some((t, m, parent))
                if (t.is_some() || m.is_some()) && parent.map(|x| x.0) == p)
        })
    }

    /// Gathers locals and computes globals, blocks in parallel, into `self.globals` only.
    pub(super) fn compute(&mut self, world: &mut World) -> Pass {
        if !self.cyclic_unchanged(world) {
            return Pass::Stale;
        }
        let view = world.view_mut::<(Option<&Transform>, Option<&LocalMatrix>, Option<&Parent>)>();
        let stale = AtomicBool::new(false);
        self.globals
            .resize(self.entities.len(), Affine3x4::IDENTITY);

        let mut parts = Vec::with_capacity(self.blocks.len());
        let mut rest = &mut self.globals[..];
        for range in &self.blocks {
            let (head, tail) = rest.split_at_mut(range.len());
            parts.push((range.clone(), head));
            rest = tail;
        }
        let (entities, parent_bits_of, parents) =
            (&self.entities, &self.parent_bits, &self.parents);
        parts.into_par_iter().for_each(|(range, globals)| {
            let entities = &entities[range.clone()];
            let expected = &parent_bits_of[range.clone()];
            let mut ok = true;
            propagate_with(&parents[range], globals, |i| {
                match view.get(entities[i]) {
                    Some((t, m, p)) if parent_bits(p.map(|p| p.0)) == expected[i] => match (m, t) {
                        // A glTF `matrix` wins over TRS and is used exactly.
                        (Some(m), _) => m.local_matrix(),
                        (None, Some(t)) => t.local_matrix(),
                        (None, None) => {
                            ok = false;
                            Affine3x4::IDENTITY
                        }
                    },
                    _ => {
                        ok = false;
                        Affine3x4::IDENTITY
                    }
                }
            });
            if !ok {
                stale.store(true, Ordering::Relaxed);
            }
        });
        if stale.load(Ordering::Relaxed) {
            Pass::Stale
        } else {
            Pass::Done
        }
    }

    /// Copies the computed globals into `GlobalTransform`, in archetype order, in parallel.
    pub(super) fn write_back(&mut self, world: &mut World) {
        let (slot_of, entities, globals) = (&self.slot_of, &self.entities, &self.globals);
        // Collected first: a Vec splits evenly across threads without par_bridge's lock.
        let batches: Vec<_> = world
            .query_mut::<(Entity, &mut GlobalTransform)>()
            .into_iter_batched(WRITE_BATCH)
            .collect();
        batches.into_par_iter().for_each(|batch| {
            for (e, g) in batch {
                if let Some(&s) = slot_of.get(e.id() as usize) {
                    if s != NO_SLOT && entities[s as usize] == e {
                        g.0 = globals[s as usize];
                    }
                }
            }
        });
    }
}
