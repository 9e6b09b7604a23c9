//! The ECS system: advances every [`AnimationPlayer`] and writes the poses.

use std::ops::Range;

use hecs::{ArchetypeColumnMut, World};
use rayon::prelude::*;
use sinew_scene::{MorphWeights, Transform};

use crate::player::{Located, MAX_SPANS, NOT_FOUND};
use crate::{AnimationPlayer, RootMotion};

/// Advances every [`AnimationPlayer`] in `world` by `dt` seconds and writes the sampled poses.
///
/// * **Reads**: `AnimationPlayer` (mutably: play heads, cursors, its pose buffers); on a
///   player's first run (binding) also the [`Transform`] and [`MorphWeights`] of its
///   instance's entities, which become its rest pose.
/// * **Writes**: [`Transform`] of every node that some clip of the player's asset animates,
///   [`MorphWeights`] of every node some clip morphs, and the [`RootMotion`] of a player's
///   entity that has one (see [`AnimationPlayer::set_root_motion`]). Nothing else; in particular not
///   `GlobalTransform`, so run this **before transform propagation** (and skinning) each
///   frame.
///
/// Players are advanced and sampled in parallel on the current rayon pool (wrap the call in
/// `ThreadPool::install` to choose the pool); each player depends only on its own state, so
/// the result is identical for any number of threads. Each player's task also writes its
/// `Transform`s, while its pose is still in cache, into rows of the world's `Transform`
/// columns that its task owns: players of instances spawned one after another own disjoint
/// rows, found once (after binding) and checked before every write. The players whose rows
/// are elsewhere (scattered by despawns, moved since they were found, not found yet) are
/// written in a sequential pass after, with the same result; so are all players while two of
/// them are bound to the same entity, where the one the world lists last wins.
/// `MorphWeights` are written in one sequential pass.
pub fn animate(world: &mut World, dt: f32) {
    {
        let mut unbound = world.query::<&mut AnimationPlayer>();
        for player in unbound.iter().filter(|p| !p.is_bound()) {
            player.bind(world);
        }
    }
    let pass = update_and_write_in_parallel(world, dt);
    let relocate = match pass {
        Pass::Done { relocate, .. } => relocate,
        Pass::NotRun => {
            let mut players: Vec<&mut AnimationPlayer> = world
                .query_mut::<&mut AnimationPlayer>()
                .into_iter()
                .collect();
            players.par_iter_mut().for_each(|p| p.update(dt));
            write_transforms_sequentially(world)
        }
    };
    if relocate {
        // For the next frame: players bound this frame, or whose targets moved.
        locate_targets(world);
    }
    for (player, motion) in world.query_mut::<(&AnimationPlayer, &mut RootMotion)>() {
        *motion = player.root_motion();
    }
    let mut morphs = world.view::<&mut MorphWeights>();
    let mut players = world.query::<&AnimationPlayer>();
    for player in players.iter() {
        let Some(binding) = &player.binding else {
            continue;
        };
        for &(entity, start, len) in &binding.weight_targets {
            if let Some(w) = morphs.get_mut(entity) {
                let src = &player.pose_weights[start..start + len];
                w.0.clear();
                w.0.extend_from_slice(src);
            }
        }
    }
}

/// Chunks of players per thread for the parallel pass: enough for rayon to balance.
const CHUNKS_PER_THREAD: usize = 8;

/// What [`update_and_write_in_parallel`] did.
#[derive(Debug, PartialEq)]
enum Pass {
    /// Every player updated and every `Transform` written, each player's from its own task
    /// where it could (`sequential` counts the players written in the sequential pass after:
    /// not located yet, rows outside their chunk's, or not where located). `relocate`: some
    /// player needs [`locate_targets`].
    Done { sequential: usize, relocate: bool },
    /// Nothing done: two players are bound to the same entity, so the order of the writes
    /// matters and the sequential pass must do them all.
    NotRun,
}

/// Finds, for every bound player not yet located, the archetype and row of each transform
/// target (one scan of the `Transform` archetypes' entity ids, run only in a frame that found
/// some player needing it: after binding, or after a target was not where it was found
/// before), and notes for every player whether some other player is bound to one of its
/// targets.
fn locate_targets(world: &mut World) {
    // Entity id → (archetype index, row), for the archetypes with a `Transform`.
    let mut location: Vec<(u32, u32)> = Vec::new();
    for (k, archetype) in world.archetypes().enumerate() {
        if !archetype.has::<Transform>() {
            continue;
        }
        for (row, &id) in archetype.ids().iter().enumerate() {
            let id = id as usize;
            if location.len() <= id {
                location.resize(id + 1, (NOT_FOUND, 0));
            }
            location[id] = (k as u32, row as u32);
        }
    }
    // Players bound per entity id (saturating at 2): shared targets.
    let mut bound = vec![0u8; location.len()];
    let mut players = world.query::<&mut AnimationPlayer>();
    for player in players.iter() {
        let AnimationPlayer { binding, nodes, .. } = player;
        let Some(binding) = binding.as_mut() else {
            continue;
        };
        for &(_, e) in &binding.transform_targets {
            if let Some(n) = bound.get_mut(e.id() as usize) {
                *n = n.saturating_add(1).min(2);
            }
        }
        if binding.located.is_some() {
            continue;
        }
        let mut located = Located::default();
        let mut overflow = false;
        for &(_, e) in &binding.transform_targets {
            // The row of a live entity with this id is this entity's only if the generation
            // matches too.
            let found = match location.get(e.id() as usize) {
                Some(&(k, row)) if k != NOT_FOUND && world.contains(e) => (k, row),
                _ => (NOT_FOUND, 0),
            };
            located.rows.push(found);
            if found.0 == NOT_FOUND {
                continue;
            }
            let (k, row) = found;
            let count = located.span_count as usize;
            match located.spans[..count].iter_mut().find(|s| s.0 == k) {
                Some(span) => {
                    span.1 = span.1.min(row);
                    span.2 = span.2.max(row + 1);
                }
                None if count < MAX_SPANS => {
                    located.spans[count] = (k, row, row + 1);
                    located.span_count += 1;
                }
                None => overflow = true,
            }
        }
        // Compact: in each archetype the targets' span holds no more rows than the
        // instance has entities there, as when the instance was spawned in one go. A player
        // whose rows were scattered (despawns elsewhere move other entities into the holes)
        // is not, and does not widen its chunk's rows.
        let spans = &located.spans[..located.span_count as usize];
        located.compact = !overflow
            && spans.iter().all(|&(k, start, end)| {
                let here = nodes
                    .iter()
                    .flatten()
                    .filter(|e| location.get(e.id() as usize).is_some_and(|l| l.0 == k))
                    .count();
                (end - start) as usize <= here
            });
        binding.located = Some(located);
    }
    for player in players.iter() {
        let Some(binding) = player.binding.as_mut() else {
            continue;
        };
        let shares = binding
            .transform_targets
            .iter()
            .any(|(_, e)| bound.get(e.id() as usize).is_some_and(|&n| n > 1));
        if let Some(located) = binding.located.as_mut() {
            located.shares = shares;
        }
    }
}

/// One chunk's share of the world's `Transform` columns: per archetype index, the rows
/// `first..first + rows.len()` of that archetype's column, if the chunk's players touch it.
type Pieces<'a> = Vec<Option<(u32, &'a mut [Transform])>>;

/// Updates every player and writes its `Transform`s from its own task, chunks of players in
/// parallel, each chunk owning the rows its players' targets were located at; then writes,
/// in one sequential pass, the players that could not be written so (see [`Pass`]).
fn update_and_write_in_parallel(world: &mut World, dt: f32) -> Pass {
    let world = &*world;
    let archetypes: Vec<_> = world.archetypes().collect();
    let ids: Vec<&[u32]> = archetypes.iter().map(|a| a.ids()).collect();
    // Liveness through a view: `View::contains` is generic and inlines into the write loop,
    // where `World::contains` is a call (16 instructions a target, callgrind).
    let alive = world.view::<()>();
    let mut players = world.query::<&mut AnimationPlayer>();
    let mut players: Vec<&mut AnimationPlayer> = players.iter().collect();
    let chunk_len = players
        .len()
        .div_ceil(rayon::current_num_threads().max(1) * CHUNKS_PER_THREAD)
        .max(1);

    // Each chunk's rows per archetype (in parallel, each player's state read by a worker):
    // the union of its compact players' spans. A player whose rows are scattered does not
    // widen it; if its rows happen to be inside anyway, its task writes it all the same.
    let kinds = archetypes.len();
    struct Plan {
        rows: Vec<Range<u32>>,
        shares: bool,
        pending: bool,
    }
    let plans: Vec<Plan> = players
        .par_chunks(chunk_len)
        .map(|chunk| {
            #[allow(clippy::reversed_empty_ranges)] // u32::MAX..0: no row yet
            let mut plan = Plan {
                rows: vec![u32::MAX..0; kinds],
                shares: false,
                pending: false,
            };
            for player in chunk {
                let Some(binding) = &player.binding else {
                    continue;
                };
                let Some(located) = &binding.located else {
                    plan.pending = true;
                    continue;
                };
                plan.shares |= located.shares;
                if located.compact {
                    for &(k, start, end) in &located.spans[..located.span_count as usize] {
                        if let Some(r) = plan.rows.get_mut(k as usize) {
                            r.start = r.start.min(start);
                            r.end = r.end.max(end);
                        }
                    }
                }
            }
            plan
        })
        .collect();
    if plans.iter().any(|p| p.shares) {
        return Pass::NotRun;
    }
    let pending = plans.iter().any(|p| p.pending);
    let chunks = plans.len();
    let rows = |c: usize, k: usize| &plans[c].rows[k];
    let mut columns: Vec<Option<ArchetypeColumnMut<Transform>>> = Vec::with_capacity(kinds);
    for (k, archetype) in archetypes.iter().enumerate() {
        let touched = (0..chunks).any(|c| !rows(c, k).is_empty());
        columns.push(if touched {
            archetype.get::<&mut Transform>()
        } else {
            None
        });
    }
    let mut pieces: Vec<Pieces> = (0..chunks).map(|_| Vec::with_capacity(kinds)).collect();
    for (k, column) in columns.iter_mut().enumerate() {
        let mut rest: &mut [Transform] = column.as_deref_mut().unwrap_or(&mut []);
        let mut offset = 0;
        for (c, piece) in pieces.iter_mut().enumerate() {
            let r = rows(c, k);
            // A chunk's rows that overlap the previous chunk's (players not in the order of
            // their rows) or pass the column's end (rows moved since they were located): no
            // piece; its players' checks fail and they are written sequentially.
            let fits =
                !r.is_empty() && r.start >= offset && (r.end - offset) as usize <= rest.len();
            if !fits {
                piece.push(None);
                continue;
            }
            let (_, tail) = std::mem::take(&mut rest).split_at_mut((r.start - offset) as usize);
            let (mine, tail) = tail.split_at_mut(r.len());
            piece.push(Some((r.start, mine)));
            rest = tail;
            offset = r.end;
        }
    }

    // In each task: update every player, write those it owns the rows of; returns the
    // indices of the others.
    let sequential: Vec<usize> = players
        .par_chunks_mut(chunk_len)
        .zip(pieces.into_par_iter())
        .enumerate()
        .flat_map_iter(|(c, (chunk, mut pieces))| {
            let mut left = Vec::new();
            for (i, player) in chunk.iter_mut().enumerate() {
                player.update(dt);
                if !write_located(world, &alive, &ids, player, &mut pieces) {
                    left.push(c * chunk_len + i);
                }
            }
            left
        })
        .collect();
    drop(columns);
    let mut transforms = world.view::<&mut Transform>();
    let mut relocate = pending;
    for &index in &sequential {
        relocate |= write_sequentially(&ids, &mut transforms, players[index]);
    }
    Pass::Done {
        sequential: sequential.len(),
        relocate,
    }
}

/// Writes `player`'s pose to its located rows in `pieces`. Returns `false` (having written
/// the targets checked before) when a target is not in its located row any more, its row is
/// not in this chunk's pieces, or a target located without a `Transform` has one now.
fn write_located(
    world: &World,
    alive: &hecs::ViewBorrow<()>,
    ids: &[&[u32]],
    player: &AnimationPlayer,
    pieces: &mut Pieces,
) -> bool {
    let Some(binding) = &player.binding else {
        return true;
    };
    let Some(located) = &binding.located else {
        return false;
    };
    for (&(node, e), &(k, row)) in binding.transform_targets.iter().zip(&located.rows) {
        if k == NOT_FOUND {
            if world.entity(e).is_ok_and(|r| r.has::<Transform>()) {
                return false;
            }
            continue;
        }
        // The row holds this very entity: same id there, and alive with this generation.
        let holds = row_holds(ids, (k, row), e) && alive.contains(e);
        let slot = pieces
            .get_mut(k as usize)
            .and_then(Option::as_mut)
            .and_then(|(first, rows)| rows.get_mut(row.checked_sub(*first)? as usize));
        match (holds, slot, player.pose.get(node as usize)) {
            (true, Some(slot), Some(pose)) => *slot = *pose,
            _ => return false,
        }
    }
    true
}

/// Whether row `row` of archetype `k` (`ids[k]` its entity ids) holds an entity with
/// `entity`'s id; `false` for `k == NOT_FOUND`. (Whether that entity is `entity`, of the same
/// generation, is for the caller to check where it matters.)
fn row_holds(ids: &[&[u32]], (k, row): (u32, u32), entity: hecs::Entity) -> bool {
    k != NOT_FOUND
        && ids
            .get(k as usize)
            .and_then(|ids| ids.get(row as usize))
            .is_some_and(|&id| id == entity.id())
}

/// Writes `player`'s `Transform`s through `transforms`, and forgets where its targets were
/// located if one of them is not there any more (a row that moved, a target that gained or
/// lost its `Transform`), to be located again next frame. Returns whether the player needs
/// locating.
fn write_sequentially(
    ids: &[&[u32]],
    transforms: &mut hecs::ViewBorrow<&mut Transform>,
    player: &mut AnimationPlayer,
) -> bool {
    let AnimationPlayer { binding, pose, .. } = player;
    let Some(binding) = binding else {
        return false;
    };
    let mut stale = false;
    for (j, &(node, entity)) in binding.transform_targets.iter().enumerate() {
        let written = match (transforms.get_mut(entity), pose.get(node as usize)) {
            (Some(t), Some(pose)) => {
                *t = *pose;
                true
            }
            _ => false,
        };
        if let Some(&located) = binding.located.as_ref().and_then(|l| l.rows.get(j)) {
            stale |= written != row_holds(ids, located, entity);
        }
    }
    if stale {
        binding.located = None;
    }
    binding.located.is_none()
}

/// The sequential write of every player's `Transform`s, in the world's order of players.
/// Returns whether some player needs locating.
fn write_transforms_sequentially(world: &World) -> bool {
    let ids: Vec<&[u32]> = world.archetypes().map(|a| a.ids()).collect();
    let mut transforms = world.view::<&mut Transform>();
    let mut players = world.query::<&mut AnimationPlayer>();
    let mut relocate = false;
    for player in players.iter() {
        relocate |= write_sequentially(&ids, &mut transforms, player);
    }
    relocate
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LoopMode;
    use glam::Vec3;
    use hecs::Entity;
    use sinew_scene::{AnimationClip, SceneInstance};
    use std::sync::Arc;

    /// The clips of `player::tests::setup`: clip 0 slides node 0 along x over 2 s; node 1 is
    /// a transform target too (another clip turns it), written at rest.
    fn clip() -> Arc<[Arc<AnimationClip>]> {
        crate::player::tests::setup().1.animations
    }

    /// A player of `nodes`, started `offset` seconds into the looping clip.
    fn player(
        animations: &Arc<[Arc<AnimationClip>]>,
        nodes: [Entity; 2],
        offset: f32,
    ) -> AnimationPlayer {
        let instance = SceneInstance {
            anchor: None,
            roots: vec![nodes[0]],
            nodes: nodes.iter().copied().map(Some).collect(),
            animations: animations.clone(),
        };
        let mut p = AnimationPlayer::new(&instance).unwrap();
        let clip = p.play(0).unwrap();
        clip.set_loop_mode(LoopMode::Repeat);
        clip.seek(offset);
        p
    }

    /// What a sequential write leaves: each target's `Transform` from the last player listed
    /// that is bound to it (checked: every player's targets hold their pose, or a later
    /// player's).
    fn assert_poses_written(world: &World) {
        let mut expected: Vec<(Entity, Transform)> = Vec::new();
        for p in world.query::<&AnimationPlayer>().iter() {
            for &(node, e) in &p.binding.as_ref().unwrap().transform_targets {
                expected.retain(|(x, _)| *x != e);
                expected.push((e, p.pose()[node as usize]));
            }
        }
        for (e, t) in expected {
            if let Ok(actual) = world.get::<&Transform>(e) {
                assert_eq!(*actual, t, "{e:?}");
            }
        }
    }

    fn in_pool<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(f)
    }

    /// `instances` instances of two nodes each, with a player entity after each; with
    /// `interleaved`, the first nodes of all instances are spawned before all second nodes,
    /// and the players in reverse order, so that chunks of players span overlapping rows.
    fn crowd(instances: usize, interleaved: bool) -> World {
        let animations = clip();
        let mut world = World::new();
        let nodes: Vec<[Entity; 2]> = if interleaved {
            let first: Vec<_> = (0..instances)
                .map(|_| world.spawn((Transform::IDENTITY,)))
                .collect();
            let second: Vec<_> = (0..instances)
                .map(|_| world.spawn((Transform::IDENTITY,)))
                .collect();
            first
                .into_iter()
                .zip(second)
                .map(|(a, b)| [a, b])
                .rev()
                .collect()
        } else {
            (0..instances)
                .map(|_| {
                    [
                        world.spawn((Transform::IDENTITY,)),
                        world.spawn((Transform::IDENTITY,)),
                    ]
                })
                .collect()
        };
        for (i, n) in nodes.into_iter().enumerate() {
            world.spawn((player(&animations, n, i as f32 * 0.01),));
        }
        world
    }

    fn transforms(world: &World) -> Vec<(Entity, Transform)> {
        world
            .query::<(Entity, &Transform)>()
            .iter()
            .map(|(e, t)| (e, *t))
            .collect()
    }

    #[test]
    fn players_write_their_poses_in_parallel_or_in_sequence_alike() {
        for interleaved in [false, true] {
            let run = |threads| {
                let mut world = crowd(300, interleaved);
                in_pool(threads, || {
                    animate(&mut world, 0.0); // binds and locates
                    for _ in 0..5 {
                        animate(&mut world, 0.1);
                        assert_poses_written(&world);
                    }
                    // Which pass wrote them: each player's task (its own rows), or, when
                    // each player's rows are far apart, the sequential pass.
                    let pass = update_and_write_in_parallel(&mut world, 0.1);
                    for p in world.query::<&AnimationPlayer>().iter() {
                        assert!(!p.binding.as_ref().unwrap().located.as_ref().unwrap().shares);
                    }
                    let sequential = if interleaved { 300 } else { 0 };
                    let relocate = false;
                    assert_eq!(
                        pass,
                        Pass::Done {
                            sequential,
                            relocate
                        },
                        "threads {threads}"
                    );
                });
                transforms(&world)
            };
            let one = run(1);
            assert_eq!(one, run(4));
            assert_ne!(one[0].1, one[2].1, "instances at different times differ");
        }
    }

    #[test]
    fn an_entity_despawned_after_binding_is_not_written_even_with_its_id_reused() {
        let animations = clip();
        let mut world = World::new();
        let a = world.spawn((Transform::IDENTITY,));
        let b = world.spawn((Transform::IDENTITY,)); // the archetype's last row
        world.spawn((player(&animations, [a, b], 0.5),));
        in_pool(2, || animate(&mut world, 0.1));
        world.despawn(b).unwrap();
        let sentinel = Transform::from_translation(Vec3::splat(7.0));
        let reused = world.spawn((sentinel,));
        assert_eq!(reused.id(), b.id(), "hecs reuses the id, in the same row");
        for _ in 0..3 {
            in_pool(2, || animate(&mut world, 0.1));
            assert_eq!(*world.get::<&Transform>(reused).unwrap(), sentinel);
            assert_poses_written(&world); // `a` still animated
        }
    }

    #[test]
    fn a_target_that_moved_or_gained_a_transform_is_written_and_found_again() {
        let animations = clip();
        let mut world = World::new();
        let a = world.spawn((Transform::IDENTITY,));
        let b = world.spawn((7u32,)); // no Transform yet; node 0, the one that slides
        world.spawn((player(&animations, [b, a], 0.5),));
        let others: Vec<_> = (0..50)
            .map(|_| {
                let n = [
                    world.spawn((Transform::IDENTITY,)),
                    world.spawn((Transform::IDENTITY,)),
                ];
                world.spawn((player(&animations, n, 0.3),));
                n
            })
            .collect();
        in_pool(2, || animate(&mut world, 0.1));
        assert!(world.get::<&Transform>(b).is_err());
        // `b` gains a Transform, `a` moves to another archetype, one of the others too.
        world.insert_one(b, Transform::IDENTITY).unwrap();
        world.insert_one(a, 1.5f64).unwrap();
        world.insert_one(others[10][1], 2.5f64).unwrap();
        let mut sequential = Vec::new();
        for _ in 0..3 {
            let pass = in_pool(2, || update_and_write_in_parallel(&mut world, 0.1));
            let Pass::Done { sequential: n, .. } = pass else {
                panic!("{pass:?}");
            };
            sequential.push(n);
            assert_poses_written(&world);
            assert_ne!(*world.get::<&Transform>(b).unwrap(), Transform::IDENTITY);
            in_pool(2, || animate(&mut world, 0.1));
            assert_poses_written(&world);
        }
        // The first frame finds the targets moved and writes those players sequentially;
        // located again, most are written by their tasks from the next frame on. Those whose
        // rows the moves scattered (the instances whose entities filled the holes) stay in
        // the sequential pass.
        assert!(sequential[1] < sequential[0], "{sequential:?}");
        assert_eq!(sequential[1], sequential[2], "{sequential:?}");
    }

    #[test]
    fn the_player_listed_last_wins_a_shared_entity() {
        let animations = clip();
        for threads in [1, 4] {
            let mut world = World::new();
            let shared = [
                world.spawn((Transform::IDENTITY,)),
                world.spawn((Transform::IDENTITY,)),
            ];
            for i in 0..40 {
                world.spawn((player(&animations, shared, i as f32 * 0.02),));
            }
            in_pool(threads, || {
                for _ in 0..3 {
                    animate(&mut world, 0.1);
                    assert_poses_written(&world);
                }
            });
            // Noticed, so that all their writes go in order through the sequential pass.
            for p in world.query::<&AnimationPlayer>().iter() {
                assert!(p.binding.as_ref().unwrap().located.as_ref().unwrap().shares);
            }
            assert_eq!(
                in_pool(threads, || update_and_write_in_parallel(&mut world, 0.1)),
                Pass::NotRun
            );
        }
    }
}
