//! Property and stress tests of transform propagation against a straightforward recursive
//! reference (small depth; the real code has no recursion).

use std::collections::HashMap;

use glam::{Mat4, Quat, Vec3};
use hecs::{Entity, World};
use proptest::prelude::*;
use sinew_scene::{Affine3x4, Children, GlobalTransform, LocalMatrix, Parent, Transform};
use sinew_transform::{
    despawn_recursive, local_to_global, remove_parent, set_parent, Local, Prefetch, TransformError,
    TransformPropagation, NO_PARENT,
};

/// The reference: global = reference(parent) · local, by recursion, from the components.
fn reference(world: &World) -> HashMap<Entity, Mat4> {
    fn local(world: &World, e: Entity) -> Option<Mat4> {
        if let Ok(m) = world.get::<&LocalMatrix>(e) {
            return Some(m.0);
        }
        world.get::<&Transform>(e).ok().map(|t| t.compute_matrix())
    }
    fn global(world: &World, e: Entity, memo: &mut HashMap<Entity, Mat4>, depth: usize) -> Mat4 {
        assert!(depth < 10_000, "cycle in reference");
        if let Some(&g) = memo.get(&e) {
            return g;
        }
        let l = local(world, e).unwrap();
        let parent = world
            .get::<&Parent>(e)
            .ok()
            .map(|p| p.0)
            .filter(|&p| local(world, p).is_some());
        let g = match parent {
            Some(p) => global(world, p, memo, depth + 1) * l,
            None => l,
        };
        memo.insert(e, g);
        g
    }
    let nodes: Vec<Entity> = world
        .iter()
        .map(|e| e.entity())
        .filter(|&e| local(world, e).is_some())
        .collect();
    let mut memo = HashMap::new();
    for e in nodes {
        global(world, e, &mut memo, 0);
    }
    memo
}

fn assert_matches_reference(world: &World) {
    let expected = reference(world);
    for (&e, &g) in &expected {
        let got = world
            .get::<&GlobalTransform>(e)
            .unwrap_or_else(|_| panic!("{e:?} has no GlobalTransform"))
            .0;
        // Equal values: the affine product gives the rows of the `Mat4` product bit for bit,
        // except that a zero may differ in sign (the reference's last rows hold `0 · scale`).
        assert_eq!(got, Affine3x4::from_mat4(g), "{e:?}: {got:?} != {g}");
    }
}

/// Parent/Children agree both ways.
fn assert_consistent(world: &World) {
    for (e, p) in world.query::<(Entity, &Parent)>().iter() {
        let children = world.get::<&Children>(p.0).expect("parent has Children");
        assert_eq!(children.0.iter().filter(|&&c| c == e).count(), 1);
    }
    for (e, c) in world.query::<(Entity, &Children)>().iter() {
        for &child in &c.0 {
            assert_eq!(world.get::<&Parent>(child).map(|p| p.0).ok(), Some(e));
        }
    }
}

fn trs() -> impl Strategy<Value = Transform> {
    (
        prop::array::uniform3(-2.0f32..2.0),
        prop::array::uniform4(-1.0f32..1.0),
        prop::array::uniform3(0.5f32..1.5),
    )
        .prop_map(|(t, q, s)| {
            let q = Quat::from_array(q);
            Transform {
                translation: Vec3::from(t),
                rotation: if q.length() > 1e-3 {
                    q.normalize()
                } else {
                    Quat::IDENTITY
                },
                scale: Vec3::from(s),
            }
        })
}

/// A random forest: for node i, `None` (root) or a parent index below i; a local transform;
/// whether it also carries a `LocalMatrix`; and a spawn order.
/// Parent of each node, its local (and whether it is a `LocalMatrix` too), spawn order.
type Forest = (Vec<Option<usize>>, Vec<(Transform, bool)>, Vec<usize>);

fn forest(max: usize) -> impl Strategy<Value = Forest> {
    (1..max).prop_flat_map(|n| {
        let parents = (0..n)
            .map(|i| {
                if i == 0 {
                    Just(None).boxed()
                } else {
                    prop_oneof![
                        1 => Just(None),
                        6 => (0..i).prop_map(Some),
                        // Deep chains: the previous node.
                        3 => Just(Some(i - 1)),
                    ]
                    .boxed()
                }
            })
            .collect::<Vec<_>>();
        let locals = prop::collection::vec((trs(), prop::bool::weighted(0.2)), n);
        let order = Just((0..n).collect::<Vec<_>>()).prop_shuffle();
        (parents, locals, order)
    })
}

fn spawn_forest(
    world: &mut World,
    parents: &[Option<usize>],
    locals: &[(Transform, bool)],
    order: &[usize],
) -> Vec<Entity> {
    let mut entities = vec![Entity::DANGLING; parents.len()];
    for &i in order {
        let (t, as_matrix) = locals[i];
        entities[i] = if as_matrix {
            world.spawn((
                t,
                LocalMatrix(t.compute_matrix() * Mat4::from_scale(Vec3::splat(1.1))),
            ))
        } else {
            world.spawn((t,))
        };
    }
    for (i, p) in parents.iter().enumerate() {
        if let Some(p) = *p {
            set_parent(world, entities[i], entities[p]).unwrap();
        }
    }
    entities
}

fn run_with_threads(world: &mut World, threads: usize) -> TransformPropagation {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut propagation = TransformPropagation::new();
    pool.install(|| propagation.run(world)).unwrap();
    propagation
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_forests_match_recursive_reference((parents, locals, order) in forest(200)) {
        let mut world = World::new();
        spawn_forest(&mut world, &parents, &locals, &order);
        let propagation = run_with_threads(&mut world, 1);
        prop_assert_eq!(propagation.len(), parents.len());
        prop_assert_eq!(propagation.root_count(), parents.iter().filter(|p| p.is_none()).count());
        assert_matches_reference(&world);
    }

    #[test]
    fn slice_job_matches_recursive_reference((parents, locals, _order) in forest(200)) {
        // The nodes are already parent-before-child by construction.
        let idx: Vec<u32> = parents.iter().map(|p| p.map_or(NO_PARENT, |p| p as u32)).collect();
        let locals: Vec<Local> = locals.iter().map(|&(t, m)| if m { Local::Matrix(t.compute_matrix()) } else { Local::Trs(t) }).collect();
        let mut globals = vec![Affine3x4::NAN; idx.len()];
        local_to_global(&idx, &locals, &mut globals).unwrap();
        fn r(i: usize, parents: &[Option<usize>], locals: &[Local]) -> Mat4 {
            let l = match locals[i] { Local::Trs(t) => t.compute_matrix(), Local::Matrix(m) => m };
            match parents[i] { Some(p) => r(p, parents, locals) * l, None => l }
        }
        for (i, g) in globals.iter().enumerate() {
            prop_assert_eq!(*g, Affine3x4::from_mat4(r(i, &parents, &locals)));
        }
    }

    #[test]
    fn parallel_is_bit_identical_to_single_threaded((parents, locals, order) in forest(3000)) {
        let mut a = World::new();
        let ea = spawn_forest(&mut a, &parents, &locals, &order);
        let mut b = World::new();
        let eb = spawn_forest(&mut b, &parents, &locals, &order);
        run_with_threads(&mut a, 1);
        run_with_threads(&mut b, 4);
        let mut c = World::new();
        let ec = spawn_forest(&mut c, &parents, &locals, &order);
        TransformPropagation::new().run_single_threaded(&mut c).unwrap();
        for (x, z) in ea.iter().zip(&ec) {
            prop_assert_eq!(
                a.get::<&GlobalTransform>(*x).unwrap().0.to_rows_array().map(f32::to_bits),
                c.get::<&GlobalTransform>(*z).unwrap().0.to_rows_array().map(f32::to_bits)
            );
        }
        for (x, y) in ea.iter().zip(&eb) {
            let gx = a.get::<&GlobalTransform>(*x).unwrap().0.to_rows_array().map(f32::to_bits);
            let gy = b.get::<&GlobalTransform>(*y).unwrap().0.to_rows_array().map(f32::to_bits);
            prop_assert_eq!(gx, gy);
        }
    }

    #[test]
    fn random_edits_keep_hierarchy_consistent_and_cache_correct(
        (parents, locals, order) in forest(40),
        ops in prop::collection::vec((0u8..8, any::<prop::sample::Index>(), any::<prop::sample::Index>(), trs()), 1..40),
    ) {
        let mut world = World::new();
        let mut alive = spawn_forest(&mut world, &parents, &locals, &order);
        let mut propagation = TransformPropagation::new();
        propagation.run(&mut world).unwrap();
        for (op, a, b, t) in ops {
            let ea = alive[a.index(alive.len())];
            let eb = alive[b.index(alive.len())];
            match op {
                0 | 1 => { let _ = set_parent(&mut world, ea, eb); }
                2 => { remove_parent(&mut world, ea).unwrap(); }
                3 => { despawn_recursive(&mut world, ea).unwrap(); }
                4 => {
                    let e = world.spawn((t,));
                    if b.index(2) == 0 { set_parent(&mut world, e, eb).unwrap(); }
                    alive.push(e);
                }
                5 => { *world.get::<&mut Transform>(ea).unwrap() = t; }
                6 => { world.insert_one(ea, LocalMatrix(t.compute_matrix())).unwrap(); }
                _ => { let _ = world.remove_one::<LocalMatrix>(ea); }
            }
            alive.retain(|&e| world.contains(e));
            if alive.is_empty() {
                alive.push(world.spawn((t,)));
            }
            assert_consistent(&world);
            let before = propagation.rebuild_count();
            propagation.run(&mut world).unwrap();
            assert_matches_reference(&world);
            // Nothing changed: no rebuild.
            let after = propagation.rebuild_count();
            propagation.run(&mut world).unwrap();
            prop_assert_eq!(propagation.rebuild_count(), after);
            prop_assert!(after - before <= 1);
            prop_assert_eq!(propagation.len(), alive.len());
        }
    }

    #[test]
    fn plain_hecs_edits_are_detected(
        (parents, locals, order) in forest(40),
        ops in prop::collection::vec((0u8..5, any::<prop::sample::Index>(), any::<prop::sample::Index>(), trs()), 1..30),
    ) {
        let mut world = World::new();
        let mut alive = spawn_forest(&mut world, &parents, &locals, &order);
        // Tiny chunks on three threads, so the parallel pass has to notice the edits too.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        let mut parallel = TransformPropagation::new().with_min_chunk_nodes(1);
        let mut propagation = TransformPropagation::new();
        propagation.run(&mut world).unwrap();
        for (step, (op, a, b, t)) in ops.into_iter().enumerate() {
            let ea = alive[a.index(alive.len())];
            let eb = alive[b.index(alive.len())];
            match op {
                // Reparent with a raw insert, unless that would make a cycle.
                0 => {
                    let mut cursor = Some(eb);
                    let mut cycle = false;
                    while let Some(c) = cursor {
                        if c == ea { cycle = true; break; }
                        cursor = world.get::<&Parent>(c).ok().map(|p| p.0);
                    }
                    if !cycle { world.insert_one(ea, Parent(eb)).unwrap(); }
                }
                1 => { let _ = world.remove_one::<Parent>(ea); }
                // Raw despawn (children become roots: their Parent dangles).
                2 => { world.despawn(ea).unwrap(); }
                // Despawn one and spawn one: the node count stays the same.
                3 => {
                    world.despawn(ea).unwrap();
                    let e = world.spawn((t, Parent(eb)));
                    alive.push(e);
                }
                _ => {
                    let _ = world.remove_one::<Transform>(ea);
                }
            }
            alive.retain(|&e| world.satisfies::<hecs::Or<&Transform, &LocalMatrix>>(e));
            if alive.is_empty() {
                alive.push(world.spawn((t,)));
            }
            if step % 2 == 0 {
                propagation.run(&mut world).unwrap();
                prop_assert_eq!(propagation.len(), alive.len());
            } else {
                pool.install(|| parallel.run(&mut world)).unwrap();
                prop_assert_eq!(parallel.len(), alive.len());
            }
            assert_matches_reference(&world);
        }
    }
}

#[test]
fn hundred_thousand_node_chain() {
    let mut world = World::new();
    let step = Transform {
        translation: Vec3::new(0.0, 0.001, 0.0),
        rotation: Quat::from_rotation_z(1e-4),
        scale: Vec3::ONE,
    };
    let mut entities = Vec::new();
    let mut prev: Option<Entity> = None;
    for _ in 0..100_000 {
        let e = match prev {
            Some(p) => world.spawn((step, Parent(p))),
            None => world.spawn((step,)),
        };
        entities.push(e);
        prev = Some(e);
    }
    let mut propagation = TransformPropagation::new();
    propagation.run(&mut world).unwrap();
    assert_eq!(propagation.root_count(), 1);
    // Iterative reference: the running product.
    let mut g = Mat4::IDENTITY;
    for (i, &e) in entities.iter().enumerate() {
        g = if i == 0 {
            step.compute_matrix()
        } else {
            g * step.compute_matrix()
        };
        assert_eq!(
            world.get::<&GlobalTransform>(e).unwrap().0,
            Affine3x4::from_mat4(g),
            "node {i}"
        );
    }
}

#[test]
fn wide_fan_out() {
    let mut world = World::new();
    let root = world.spawn((Transform::from_translation(Vec3::X),));
    let kids: Vec<Entity> = (0..50_000)
        .map(|i| {
            world.spawn((
                Transform::from_translation(Vec3::Y * i as f32),
                Parent(root),
            ))
        })
        .collect();
    TransformPropagation::new().run(&mut world).unwrap();
    for (i, &k) in kids.iter().enumerate() {
        let p = world.get::<&GlobalTransform>(k).unwrap().0.translation();
        assert_eq!(p, Vec3::new(1.0, i as f32, 0.0));
    }
}

#[test]
fn no_rebuild_without_changes_and_rebuild_on_mark() {
    let mut world = World::new();
    let a = world.spawn((Transform::IDENTITY,));
    let b = world.spawn((Transform::IDENTITY,));
    set_parent(&mut world, b, a).unwrap();
    let mut p = TransformPropagation::new();
    p.run(&mut world).unwrap();
    p.run(&mut world).unwrap();
    assert_eq!(p.rebuild_count(), 1);
    // Moving a node is not a hierarchy change.
    world.get::<&mut Transform>(a).unwrap().translation = Vec3::Z;
    p.run(&mut world).unwrap();
    assert_eq!(p.rebuild_count(), 1);
    assert_eq!(
        world.get::<&GlobalTransform>(b).unwrap().0.translation(),
        Vec3::Z
    );
    // Unrelated entities do not trigger rebuilds either.
    world.spawn((42u32,));
    p.run(&mut world).unwrap();
    assert_eq!(p.rebuild_count(), 1);
    p.mark_hierarchy_changed();
    p.run(&mut world).unwrap();
    assert_eq!(p.rebuild_count(), 2);
}

#[test]
fn parent_without_transform_makes_a_root() {
    let mut world = World::new();
    let bare = world.spawn(());
    let child = world.spawn((Transform::from_translation(Vec3::X),));
    set_parent(&mut world, child, bare).unwrap();
    let mut p = TransformPropagation::new();
    p.run(&mut world).unwrap();
    assert_eq!(p.root_count(), 1);
    assert_eq!(
        world.get::<&GlobalTransform>(child).unwrap().0,
        Affine3x4::from_mat4(Mat4::from_translation(Vec3::X))
    );
    // The parent becomes a node later: detected (count changed).
    world
        .insert_one(bare, Transform::from_translation(Vec3::Y))
        .unwrap();
    p.run(&mut world).unwrap();
    assert_eq!(
        world
            .get::<&GlobalTransform>(child)
            .unwrap()
            .0
            .translation(),
        Vec3::new(1.0, 1.0, 0.0)
    );
}

#[test]
fn raw_parent_cycle_is_an_error_not_a_hang() {
    let mut world = World::new();
    let root = world.spawn((Transform::IDENTITY,));
    let a = world.spawn((Transform::IDENTITY,));
    let b = world.spawn((Transform::IDENTITY, Parent(a)));
    let below = world.spawn((Transform::IDENTITY, Parent(b)));
    world.insert_one(a, Parent(b)).unwrap();
    let mut p = TransformPropagation::new();
    match p.run(&mut world) {
        Err(TransformError::Cycle(mut es)) => {
            es.sort();
            let mut want = vec![a, b, below];
            want.sort();
            assert_eq!(es, want);
        }
        other => panic!("{other:?}"),
    }
    assert!(world.get::<&GlobalTransform>(root).is_ok());
    // Breaking the cycle with a plain hecs call is noticed.
    world.remove_one::<Parent>(a).unwrap();
    p.run(&mut world).unwrap();
    assert_matches_reference(&world);
}

/// Trees spawned one after another (the usual layout, where each parallel chunk owns its own
/// rows of every archetype), then the same after moving some roots to another archetype (rows
/// interleave: the buffered parallel path): bit-identical to one thread either way.
#[test]
fn parallel_layouts_are_bit_identical_to_single_threaded() {
    struct Marker;
    let shape: [Option<usize>; 6] = [None, Some(0), Some(1), Some(1), Some(0), Some(4)];
    let spawn = |world: &mut World| -> Vec<Entity> {
        let mut all = Vec::new();
        for tree in 0..300 {
            let mut nodes: Vec<Entity> = Vec::new();
            for (n, p) in shape.iter().enumerate() {
                let t = Transform {
                    translation: Vec3::new(tree as f32, n as f32 * 0.1, 0.0),
                    rotation: Quat::from_rotation_y(0.1 * n as f32 + 0.01 * tree as f32),
                    scale: Vec3::splat(1.0 + 0.01 * n as f32),
                };
                let e = match p {
                    None => world.spawn((t, GlobalTransform::default())),
                    Some(p) => world.spawn((t, GlobalTransform::default(), Parent(nodes[*p]))),
                };
                nodes.push(e);
            }
            all.extend(nodes);
        }
        all
    };
    let bits = |world: &World, es: &[Entity]| -> Vec<[u32; 12]> {
        es.iter()
            .map(|&e| {
                world
                    .get::<&GlobalTransform>(e)
                    .unwrap()
                    .0
                    .to_rows_array()
                    .map(f32::to_bits)
            })
            .collect()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    for interleave in [false, true] {
        let mut one = World::new();
        let e1 = spawn(&mut one);
        let mut many = World::new();
        let e4 = spawn(&mut many);
        if interleave {
            for w in [&mut one, &mut many] {
                let roots: Vec<Entity> = w
                    .query::<hecs::Without<Entity, &Parent>>()
                    .iter()
                    .step_by(3)
                    .collect();
                for r in roots {
                    w.insert_one(r, Marker).unwrap();
                }
            }
        }
        TransformPropagation::new()
            .run_single_threaded(&mut one)
            .unwrap();
        let expected = bits(&one, &e1);
        // The prefetch hints (given on CPUs with AVX2) never change a bit, on either path.
        for prefetch in [Prefetch::Auto, Prefetch::Always, Prefetch::Never] {
            // Cleared first, so that each run has to write every matrix again.
            for w in [&mut one, &mut many] {
                for g in w.query_mut::<&mut GlobalTransform>() {
                    *g = GlobalTransform::default();
                }
            }
            let mut hinted = TransformPropagation::new().with_prefetch(prefetch);
            hinted.run_single_threaded(&mut one).unwrap();
            assert_eq!(bits(&one, &e1), expected, "{prefetch:?}");
            let mut parallel = TransformPropagation::new()
                .with_min_chunk_nodes(1)
                .with_prefetch(prefetch);
            for _ in 0..2 {
                pool.install(|| parallel.run(&mut many)).unwrap();
            }
            assert_eq!(parallel.rebuild_count(), 1);
            assert_eq!(bits(&many, &e4), expected, "{prefetch:?}");
        }
        assert_matches_reference(&many);
    }
}

/// Builds a world with `build`, propagates it, applies `edit`, propagates again and compares
/// both results with the reference, on one thread and on two (chunks of single trees); then
/// hands the world, the propagation and `build`'s entities to `check`.
fn across_an_edit<E>(
    build: impl Fn(&mut World) -> E,
    edit: impl Fn(&mut World, &E),
    check: impl Fn(&World, &TransformPropagation, &E),
) {
    for threads in [1, 2] {
        let mut world = World::new();
        let entities = build(&mut world);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut p = TransformPropagation::new().with_min_chunk_nodes(1);
        pool.install(|| p.run(&mut world)).unwrap();
        assert_matches_reference(&world);
        edit(&mut world, &entities);
        pool.install(|| p.run(&mut world)).unwrap();
        assert_matches_reference(&world);
        check(&world, &p, &entities);
    }
}

/// A node at height `y` above its parent.
fn at(y: f32) -> Transform {
    Transform::from_translation(Vec3::new(0.0, y, 0.0))
}

/// A root with two children, at heights 1, 2 and 3: the setting of the id-reuse tests.
/// Returns the root and the second child.
fn root_and_two_children(world: &mut World) -> (Entity, Entity) {
    let g = GlobalTransform::default;
    let root = world.spawn((at(1.0), g()));
    world.spawn((at(2.0), g(), Parent(root)));
    let second = world.spawn((at(3.0), g(), Parent(root)));
    (root, second)
}

/// Despawns `victim` (the last row of its archetype) and spawns a node with the same
/// components under `parent` at height `y`, which takes the victim's id and row.
fn respawn(world: &mut World, victim: Entity, parent: Entity, y: f32) -> Entity {
    world.despawn(victim).unwrap();
    let again = world.spawn((at(y), GlobalTransform::default(), Parent(parent)));
    assert_eq!(again.id(), victim.id());
    again
}

/// A despawned node whose id is reused, at the same row of the same archetype, by a new
/// entity with the same components and Parent: the dead node's children must become roots.
#[test]
fn reused_entity_id_in_the_same_row_is_noticed() {
    struct Marker;
    across_an_edit(
        |world| {
            let (root, c) = root_and_two_children(world);
            // Another archetype, so that despawning `c` moves nothing.
            let d = world.spawn((at(4.0), GlobalTransform::default(), Parent(c), Marker));
            (root, c, d)
        },
        |world, &(root, c, _)| {
            respawn(world, c, root, 3.0);
        },
        |world, _, &(_, _, d)| {
            let y = world.get::<&GlobalTransform>(d).unwrap().0.translation().y;
            assert_eq!(y, 4.0, "d's parent is dead: d is a root");
        },
    );
}

/// The same with a leaf: its id reused in the same row by a new entity with the same
/// components and Parent. The new entity gets the right matrix (the fused pass does not even
/// rebuild: only the generation changed, and no cached node has the dead one for parent);
/// giving it a child afterwards is noticed like any other spawn.
#[test]
fn reused_id_of_a_leaf_in_the_same_row_is_right() {
    struct Marker;
    across_an_edit(
        root_and_two_children,
        |world, &(root, leaf)| {
            respawn(world, leaf, root, 5.0);
        },
        |world, _, &(_, leaf)| {
            let again = world
                .query::<Entity>()
                .iter()
                .find(|e| e.id() == leaf.id())
                .unwrap();
            assert_ne!(again, leaf);
            let y = world
                .get::<&GlobalTransform>(again)
                .unwrap()
                .0
                .translation()
                .y;
            assert_eq!(y, 6.0);
        },
    );
    // A child under the reused leaf: a spawn, so a rebuild, and the child is composed with it.
    let mut world = World::new();
    let (root, leaf) = root_and_two_children(&mut world);
    let mut p = TransformPropagation::new();
    p.run(&mut world).unwrap();
    let again = respawn(&mut world, leaf, root, 5.0);
    let child = world.spawn((at(7.0), GlobalTransform::default(), Parent(again), Marker));
    p.run(&mut world).unwrap();
    assert_eq!(p.rebuild_count(), 2);
    let y = world
        .get::<&GlobalTransform>(child)
        .unwrap()
        .0
        .translation()
        .y;
    assert_eq!(y, 13.0);
    assert_matches_reference(&world);
}

/// Two siblings trade archetypes (a component added to one, removed from the other): every
/// archetype keeps its length and the node count is unchanged, every node is alive with the
/// same `Parent`; only the rows' entity ids tell that the cached rows are stale — without
/// that check `c` would be composed with `b`'s global instead of its parent `a`'s.
#[test]
fn siblings_trading_archetypes_are_noticed() {
    struct Marker;
    struct Other;
    let g = GlobalTransform::default;
    across_an_edit(
        |world| {
            let root = world.spawn((at(1.0), g()));
            let a = world.spawn((at(2.0), g(), Parent(root)));
            let b = world.spawn((at(3.0), g(), Parent(root), Marker));
            let c = world.spawn((at(4.0), g(), Parent(a), Other));
            (a, b, c)
        },
        |world, &(a, b, _)| {
            world.insert_one(a, Marker).unwrap();
            world.remove_one::<Marker>(b).unwrap();
        },
        |world, p, &(_, _, c)| {
            assert_eq!(p.rebuild_count(), 2);
            assert_eq!(
                world.get::<&GlobalTransform>(c).unwrap().0.translation().y,
                7.0
            );
        },
    );
}

/// Roots and children in consecutive rows of one archetype (a `Parent` that is not a node
/// makes a root, with the same components as its neighbours): one run of rows holds both, and
/// its products test for roots, unlike the runs without one. Bit for bit against the
/// reference, on one thread and on several.
#[test]
fn runs_mixing_roots_and_children_are_right() {
    let mut world = World::new();
    let bare = world.spawn(());
    let top = world.spawn((at(1.0), GlobalTransform::default()));
    let mut previous = top;
    for i in 0..40 {
        let parent = if i % 3 == 0 { bare } else { previous };
        let t = Transform {
            translation: Vec3::new(i as f32, 0.5, -1.0),
            rotation: Quat::from_rotation_z(0.1 * i as f32),
            scale: Vec3::new(1.0, -2.0, 0.5),
        };
        previous = world.spawn((t, GlobalTransform::default(), Parent(parent)));
    }
    for threads in [1, 2] {
        let p = run_with_threads(&mut world, threads);
        assert_eq!(p.root_count(), 1 + 14);
        assert_matches_reference(&world);
    }
}
