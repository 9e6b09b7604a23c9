//! Playback events: what happened to a player's clips since the last frame.
//!
//! [`marker_crossings`] is the job (plain slices, no ECS): given a play head's move over one
//! frame it lists, in the order they were passed, the markers crossed and the loop
//! boundaries passed. [`crate::AnimationPlayer`] runs it for each clip when recording events
//! ([`crate::AnimationPlayer::record_events`]) and queues [`AnimationEvent`]s until
//! [`crate::AnimationPlayer::drain_events`] takes them, or [`collect_events`] moves every
//! player's into one list for the frame.

use hecs::{Entity, World};
use sinew_scene::Marker;

use crate::{AnimationPlayer, LoopMode};

/// Something that happened to one clip of a player. `clip` is the clip's index in the
/// instance's `animations`.
#[derive(Clone, Debug, PartialEq)]
pub enum AnimationEvent {
    /// The clip was started (`play`, `blend`, `crossfade` or `add_additive` of a clip that was
    /// not playing).
    Started {
        /// Clip index.
        clip: usize,
    },
    /// A [`LoopMode::Once`] clip reached its end (its start, playing backwards).
    Finished {
        /// Clip index.
        clip: usize,
    },
    /// A [`LoopMode::Repeat`] clip wrapped around, or a [`LoopMode::PingPong`] clip turned at
    /// one of its ends.
    Looped {
        /// Clip index.
        clip: usize,
        /// How many times it has looped since it started, this one included.
        count: u32,
    },
    /// The clip a crossfade faded in reached its full weight.
    CrossfadeCompleted {
        /// Clip index.
        clip: usize,
    },
    /// The play head crossed a marker of the clip ([`sinew_scene::AnimationClip::markers`]).
    Marker {
        /// Clip index.
        clip: usize,
        /// Index in the clip's `markers`.
        marker: usize,
        /// The marker's name.
        name: String,
        /// The marker's time in the clip, seconds.
        time: f32,
    },
}

/// An [`AnimationEvent`] with the entity of the player it happened to, as
/// [`collect_events`] lists them.
#[derive(Clone, Debug, PartialEq)]
pub struct PlayerEvent {
    /// The entity whose [`AnimationPlayer`] reported it.
    pub entity: Entity,
    /// What happened.
    pub event: AnimationEvent,
}

/// Moves the events every [`AnimationPlayer`] in `world` has recorded to the end of `out`:
/// one list for the whole world, to read once per frame instead of player by player.
///
/// * **Reads**: `AnimationPlayer` (the event queues of those recording events, see
///   [`AnimationPlayer::record_events`]).
/// * **Writes**: those queues, left empty (their capacity kept), and `out`: each player's
///   events oldest first, players in the world's query order. Nothing is dropped: `out`
///   keeps what the engine has not taken yet, however many frames later it reads.
///
/// Run it after [`crate::animate`]; players whose events are read this way return nothing
/// from [`AnimationPlayer::drain_events`].
///
/// ```
/// use sinew_animation::events::{collect_events, PlayerEvent};
/// use sinew_animation::{animate, AnimationEvent, AnimationPlayer, LoopMode};
/// use sinew_gltf::GltfAsset;
///
/// let mut asset = GltfAsset::demo();
/// asset.add_marker("Walk", 0.25, "step")?;
/// let mut world = hecs::World::new();
/// let instance = asset.spawn(&mut world)?;
/// let mut player = AnimationPlayer::new(&instance)?;
/// player.record_events(true);
/// player.play_named("Walk")?.set_loop_mode(LoopMode::Repeat);
/// let character = world.spawn((player,));
///
/// let mut events: Vec<PlayerEvent> = Vec::new();
/// for _frame in 0..30 {
///     animate(&mut world, 1.0 / 60.0);
///     collect_events(&mut world, &mut events);
/// }
/// // Read late, after 30 frames: nothing lost.
/// assert!(events.iter().all(|e| e.entity == character));
/// assert!(matches!(events[0].event, AnimationEvent::Started { .. }));
/// assert!(events.iter().any(|e| matches!(&e.event, AnimationEvent::Marker { name, .. } if name == "step")));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn collect_events(world: &mut World, out: &mut Vec<PlayerEvent>) {
    // Two passes, so that a player with nothing queued (most of them, most frames) costs one
    // flag read: the first finds the players with events, by their place in the query's
    // order; the second takes theirs, skipping the others without reading their entities
    // (an `Entity` is read from the world's entity table, a cache line of its own).
    let pending: Vec<usize> = world
        .query_mut::<&AnimationPlayer>()
        .into_iter()
        .enumerate()
        .filter_map(|(i, player)| player.events_pending().then_some(i))
        .collect();
    let mut players = world
        .query_mut::<(Entity, &mut AnimationPlayer)>()
        .into_iter();
    let mut next = 0;
    for i in pending {
        // The world is unchanged between the passes: the same players in the same order.
        let Some((entity, player)) = players.nth(i - next) else {
            break;
        };
        next = i + 1;
        player.drain_events_into(entity, out);
    }
}

/// What [`marker_crossings`] reports, in the order the play head passed them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Crossing {
    /// Marker `i` of the slice.
    Marker(usize),
    /// A loop boundary (see [`AnimationEvent::Looped`]).
    Loop,
    /// The end of a [`LoopMode::Once`] clip (its start, backwards).
    Finished,
}

/// At most this many loop periods of one frame are reported marker by marker; a frame that
/// spans more (an enormous `dt` or speed) reports the markers of the last ones only, and
/// the loop boundaries before them as [`Crossing::Loop`]s without their markers (so the
/// work and the output of one frame stay bounded).
pub const MAX_PERIODS_PER_FRAME: usize = 256;

/// The markers and loop boundaries a play head passes in one frame.
///
/// * `from`: the play head before the frame, as [`crate::PlayingClip`] keeps it: in
///   `[0, duration]` for Once and Repeat, `[0, 2·duration)` for PingPong (the way back is
///   the second half).
/// * `to`: `from + dt · speed`, not wrapped.
/// * `include_from`: also report markers exactly at `from` (the first frame of a clip, so
///   that a marker at time 0 is reported when it starts).
///
/// The interval passed is `(from, to]` moving forwards and `[to, from)` moving backwards, so
/// a marker the play head stops exactly on is reported in that frame and not again in the
/// next. A PingPong clip passes each marker twice per cycle, once each way (a marker at 0 or
/// at the duration, where the play head turns, once). Markers outside `[0, duration]` are
/// never crossed. Results are appended to `out` in the order passed; nothing is allocated
/// when `out` has room.
///
/// ```
/// use sinew_animation::events::{marker_crossings, Crossing};
/// use sinew_animation::LoopMode;
/// use sinew_scene::Marker;
///
/// let markers = [Marker { time: 0.25, name: "step".into() }];
/// let mut out = Vec::new();
/// // A 1 s Repeat clip moved from 0.5 s by 2 s: the wrap at 1, the marker, the wrap at 2,
/// // the marker again.
/// marker_crossings(&markers, LoopMode::Repeat, 1.0, 0.5, 2.5, false, &mut out);
/// assert_eq!(out, [Crossing::Loop, Crossing::Marker(0), Crossing::Loop, Crossing::Marker(0)]);
/// ```
pub fn marker_crossings(
    markers: &[Marker],
    mode: LoopMode,
    duration: f32,
    from: f32,
    to: f32,
    include_from: bool,
    out: &mut Vec<Crossing>,
) {
    let d = duration;
    if d <= 0.0 || !from.is_finite() || !to.is_finite() || from == to {
        return;
    }
    let forward = to > from;
    let passed = Passed {
        from,
        to,
        include_from,
        forward,
    };
    let period = match mode {
        LoopMode::Once => {
            // One pass over [0, d]; the play head is clamped there.
            visit_period(out, markers, mode, d, 0.0, passed);
            return;
        }
        LoopMode::Repeat => d,
        LoopMode::PingPong => 2.0 * d,
    };
    if forward && from >= 0.0 && to < period {
        // Within the first period, forwards (most frames): the general case below with
        // `first = last = 0`, without its two `floor`s (libm calls on x86-64).
        visit_period(out, markers, mode, d, 0.0, passed);
        return;
    }
    // Periods touched: k·period + offset, k from `first` to `last` (forwards) or down from
    // `first` to `last` (backwards, where the period below also holds the boundary at its
    // top, `floor(to / period) · period`).
    let first = (from / period).floor();
    let last = if forward {
        (to / period).floor()
    } else {
        (to / period).floor() - 1.0
    };
    let span = (last - first).abs() as usize + 1;
    let max = MAX_PERIODS_PER_FRAME;
    let periods = span.min(max);
    if span > max {
        // Only the last `max` periods are reported marker by marker; the loop boundaries
        // before them (at the multiples of `duration`, for Repeat and PingPong alike) are
        // counted.
        let skipped = if forward {
            let cut = (last - (max - 1) as f32) * period;
            (cut / d).floor() - (from / d).floor()
        } else {
            let cut = (last + max as f32) * period;
            (from / d).ceil() - (cut / d).floor() - 1.0
        };
        out.extend(std::iter::repeat_n(
            Crossing::Loop,
            skipped.max(0.0) as usize,
        ));
    }
    for step in 0..periods {
        let k = if forward {
            last - (periods - 1 - step) as f32
        } else {
            last + (periods - 1 - step) as f32
        };
        visit_period(out, markers, mode, d, k * period, passed);
    }
}

/// The widest interval `(after, before)` around the play head `head` (as
/// [`crate::PlayingClip`] keeps it, see [`marker_crossings`]) that holds no position
/// [`marker_crossings`] reports: no marker, no loop boundary, no end of a Once clip. A frame
/// moving the head from `from` to `to` with `after <= from <= before` and
/// `after < to < before` crosses nothing (the interval it passes lies inside), so the player
/// need not run the job. The interval depends only on the markers, the mode and the
/// duration, not on where the head is inside it: a seek within it keeps it valid.
///
/// `backward`: where `head` is exactly on such a position, the interval below it rather than
/// the one above (the side the head is moving to). Positions are computed with the same
/// arithmetic as [`marker_crossings`]'s within the head's own period, so the comparisons
/// agree with it exactly. A Once head has nothing beyond its ends: the interval there reaches
/// the largest finite value (`f32::MIN`, `f32::MAX`), so that a head that overflows is still
/// left to the job. `(NaN, NaN)`, which no frame is inside, for a non-finite head, a
/// duration of 0, and a Repeat or PingPong head on an end moving out of its period (the
/// positions beyond are the next period's, which the job computes with another base).
pub(crate) fn quiet_interval(
    markers: &[Marker],
    mode: LoopMode,
    duration: f32,
    head: f32,
    backward: bool,
) -> (f32, f32) {
    let d = duration;
    if !head.is_finite() || d.is_nan() || d <= 0.0 {
        return (f32::NAN, f32::NAN);
    }
    let (mut after, mut before) = (f32::MIN, f32::MAX);
    let mut note = |x: f32| {
        if x < head || (x == head && !backward) {
            after = after.max(x);
        } else {
            before = before.min(x);
        }
    };
    // The ends: Loop boundaries (Repeat: 0 and d; PingPong: 0, d and 2d), Finished (Once:
    // 0 backwards, d forwards; a Once head is clamped to [0, d], and nothing lies outside).
    note(0.0);
    note(d);
    if mode == LoopMode::PingPong {
        note(2.0 * d);
    }
    for m in markers.iter().filter(|m| (0.0..=d).contains(&m.time)) {
        note(m.time);
        if mode == LoopMode::PingPong && m.time > 0.0 && m.time < d {
            note(0.0 + 2.0 * d - m.time);
        }
    }
    if mode != LoopMode::Once && (after == f32::MIN || before == f32::MAX) {
        return (f32::NAN, f32::NAN);
    }
    (after, before)
}

/// The interval one frame's play head passes: `(from, to]` forwards, `[to, from)`
/// backwards (`from` included for markers when `include_from`), as [`marker_crossings`]
/// describes.
#[derive(Clone, Copy)]
struct Passed {
    from: f32,
    to: f32,
    include_from: bool,
    forward: bool,
}

impl Passed {
    /// Whether a position passed is inside this frame's interval.
    fn contains(self, x: f32, is_marker: bool) -> bool {
        let (from, to, include_from) = (self.from, self.to, self.include_from);
        if self.forward {
            (x > from || (include_from && is_marker && x == from)) && x <= to
        } else {
            (x < from || (include_from && is_marker && x == from)) && x >= to
        }
    }

    /// Appends `what`, at position `x`, when the play head passed it this frame.
    fn emit(self, out: &mut Vec<Crossing>, x: f32, what: Crossing) {
        if self.contains(x, matches!(what, Crossing::Marker(_))) {
            out.push(what);
        }
    }
}

/// Appends the items of the period starting at `base` that the play head passed, in the
/// order it passes them (ascending offsets forwards, descending backwards), without
/// allocating. `d` is the clip's duration.
fn visit_period(
    out: &mut Vec<Crossing>,
    markers: &[Marker],
    mode: LoopMode,
    d: f32,
    base: f32,
    passed: Passed,
) {
    let valid = |m: &&Marker| (0.0..=d).contains(&m.time);
    let inner = |m: &&Marker| m.time > 0.0 && m.time < d;
    let up = markers.iter().enumerate();
    let marker = |i: usize| Crossing::Marker(i);
    match (mode, passed.forward) {
        (LoopMode::Once, true) => {
            for (i, m) in up.filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
            passed.emit(out, base + d, Crossing::Finished);
        }
        (LoopMode::Once, false) => {
            for (i, m) in up.rev().filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
            passed.emit(out, base, Crossing::Finished);
        }
        (LoopMode::Repeat, true) => {
            for (i, m) in up.filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
            passed.emit(out, base + d, Crossing::Loop);
        }
        (LoopMode::Repeat, false) => {
            passed.emit(out, base + d, Crossing::Loop);
            for (i, m) in up.rev().filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
        }
        // PingPong: out through m, the turn at d, back through 2d − m for the markers
        // strictly inside (the ends are passed once), the turn at 2d.
        (LoopMode::PingPong, true) => {
            for (i, m) in up.clone().filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
            passed.emit(out, base + d, Crossing::Loop);
            for (i, m) in up.rev().filter(|(_, m)| inner(m)) {
                passed.emit(out, base + 2.0 * d - m.time, marker(i));
            }
            passed.emit(out, base + 2.0 * d, Crossing::Loop);
        }
        (LoopMode::PingPong, false) => {
            passed.emit(out, base + 2.0 * d, Crossing::Loop);
            for (i, m) in up.clone().filter(|(_, m)| inner(m)) {
                passed.emit(out, base + 2.0 * d - m.time, marker(i));
            }
            passed.emit(out, base + d, Crossing::Loop);
            for (i, m) in up.rev().filter(|(_, m)| valid(m)) {
                passed.emit(out, base + m.time, marker(i));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Crossing::{Finished, Loop, Marker as M};

    fn markers(times: &[f32]) -> Vec<Marker> {
        times
            .iter()
            .enumerate()
            .map(|(i, &time)| Marker {
                time,
                name: format!("m{i}"),
            })
            .collect()
    }

    fn run(m: &[Marker], mode: LoopMode, from: f32, to: f32, start: bool) -> Vec<Crossing> {
        let mut out = Vec::new();
        marker_crossings(m, mode, 1.0, from, to, start, &mut out);
        out
    }

    #[test]
    fn collected_events_are_each_players_own_in_order() {
        // Two worlds played alike: one collected every few frames, one drained player by
        // player at the end. Same events per entity, same order, none lost.
        let mut asset = sinew_gltf::GltfAsset::demo();
        asset.add_marker("Walk", 0.25, "step").unwrap();
        asset.add_marker("Walk", 0.5, "other").unwrap();
        let world_with = |asset: &sinew_gltf::GltfAsset| {
            let mut world = World::new();
            let mut entities = Vec::new();
            for speed in [1.0, 2.5] {
                let instance = asset.spawn(&mut world).unwrap();
                let mut player = AnimationPlayer::new(&instance).unwrap();
                player.record_events(true);
                let clip = player.play_named("Walk").unwrap();
                clip.set_loop_mode(LoopMode::Repeat);
                clip.set_speed(speed);
                entities.push(world.spawn((player,)));
            }
            (world, entities)
        };
        let (mut collected, entities) = world_with(&asset);
        let (mut drained, _) = world_with(&asset);
        let mut list = Vec::new();
        for frame in 0..120 {
            crate::animate(&mut collected, 1.0 / 30.0);
            crate::animate(&mut drained, 1.0 / 30.0);
            if frame % 7 == 0 {
                collect_events(&mut collected, &mut list);
            }
        }
        collect_events(&mut collected, &mut list);
        for &e in &entities {
            let mine: Vec<AnimationEvent> = list
                .iter()
                .filter(|p| p.entity == e)
                .map(|p| p.event.clone())
                .collect();
            let theirs = drained
                .get::<&mut AnimationPlayer>(e)
                .unwrap()
                .drain_events();
            assert!(mine.len() > 3, "{mine:?}");
            assert_eq!(mine, theirs);
            let left = collected.get::<&AnimationPlayer>(e).unwrap().events().len();
            assert_eq!(left, 0, "the queues are left empty");
        }
    }

    #[test]
    fn one_frame_reports_what_its_pieces_report() {
        // A frame split into seven steps crosses the same markers and boundaries, in the same
        // order: checks the within-one-period shortcut against the general case too.
        let m = markers(&[0.13, 0.61, 0.9]);
        let mut seed = 7u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        for mode in [LoopMode::Repeat, LoopMode::PingPong] {
            for _ in 0..200 {
                let from = next() * 2.0;
                let to = from + (next() - 0.4) * 3.0;
                let whole = run(&m, mode, from, to, false);
                let mut pieces = Vec::new();
                for k in 0..7 {
                    let a = from + (to - from) * k as f32 / 7.0;
                    let b = from + (to - from) * (k + 1) as f32 / 7.0;
                    pieces.extend(run(&m, mode, a, b, false));
                }
                assert_eq!(whole, pieces, "{mode:?} from {from} to {to}");
            }
        }
    }

    #[test]
    fn nothing_is_crossed_inside_a_quiet_interval() {
        // For heads on markers, on ends and between, in both directions: every frame that
        // stays inside the interval (the player's test) crosses nothing in the job, and the
        // interval reaches the items around the head (a frame just past either end crosses
        // one).
        let sets = [
            markers(&[0.13, 0.61, 0.9]),
            markers(&[0.0, 0.5, 1.0]),
            markers(&[0.5, 0.5, -0.2, 1.7]),
            markers(&[]),
        ];
        let mut seed = 3u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        let mut inside = 0;
        for m in &sets {
            for mode in [LoopMode::Once, LoopMode::Repeat, LoopMode::PingPong] {
                let period = if mode == LoopMode::PingPong { 2.0 } else { 1.0 };
                let mut heads: Vec<f32> = m.iter().map(|m| m.time).collect();
                heads.extend([0.0, 1.0, 2.0 - 0.61, 0.2, 0.7, 1.3, 1.95]);
                for head in heads {
                    if !(0.0..=1.0).contains(&head) && mode != LoopMode::PingPong
                        || !(0.0..period).contains(&head) && mode != LoopMode::Once
                    {
                        continue;
                    }
                    for backward in [false, true] {
                        let (after, before) = quiet_interval(m, mode, 1.0, head, backward);
                        if after.is_nan() {
                            assert!(mode != LoopMode::Once && (head == 0.0) && backward);
                            continue;
                        }
                        assert!(
                            after <= head && head <= before,
                            "{head} in {after}..{before}"
                        );
                        for _ in 0..200 {
                            let lo = after.max(-3.0);
                            let hi = before.min(5.0);
                            let from = lo + (hi - lo) * next();
                            let to = lo + (hi - lo) * next();
                            if after < to && to < before && after <= from && from <= before {
                                inside += 1;
                                let out = run(m, mode, from, to, false);
                                assert_eq!(out, [], "{mode:?} {from} → {to} in {after}..{before}");
                            }
                        }
                        // Just past the ends (but a Once head's beyond its own): something is
                        // there.
                        for (end, outward) in [(after, -1.0f32), (before, 1.0)] {
                            if end.abs() < 1e30 {
                                let beyond = end + outward * 1e-3;
                                let from = head.clamp(after, before);
                                if from != beyond && end != from {
                                    let out = run(m, mode, from, beyond, false);
                                    assert_ne!(out, [], "{mode:?} {from} → {beyond}");
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(inside > 10_000, "{inside}");
    }

    #[test]
    fn once_forward_and_backward() {
        let m = markers(&[0.0, 0.5, 1.0]);
        // The first frame includes time 0; later frames do not.
        assert_eq!(run(&m, LoopMode::Once, 0.0, 0.4, true), [M(0)]);
        assert_eq!(run(&m, LoopMode::Once, 0.0, 0.4, false), []);
        // Stopping exactly on a marker reports it now, and not in the next frame.
        assert_eq!(run(&m, LoopMode::Once, 0.4, 0.5, false), [M(1)]);
        assert_eq!(run(&m, LoopMode::Once, 0.5, 0.6, false), []);
        // Past the end: the last marker, then Finished, once (the head is clamped at 1).
        assert_eq!(run(&m, LoopMode::Once, 0.6, 5.0, false), [M(2), Finished]);
        assert_eq!(run(&m, LoopMode::Once, 1.0, 5.0, false), []);
        // Backwards from the end through everything.
        assert_eq!(
            run(&m, LoopMode::Once, 1.0, -3.0, false),
            [M(1), M(0), Finished]
        );
    }

    #[test]
    fn repeat_several_loops_in_one_frame_in_order() {
        let m = markers(&[0.25, 0.75]);
        // 0.5 → 2.8: 0.75, wrap, 0.25, 0.75, wrap, 0.25 (2.25); 2.75 is passed too.
        assert_eq!(
            run(&m, LoopMode::Repeat, 0.5, 2.8, false),
            [M(1), Loop, M(0), M(1), Loop, M(0), M(1)]
        );
        // Backwards 0.5 → -1.3: 0.25, wrap (at 0), 0.75 (-0.25), 0.25 (-0.75), wrap (at -1),
        // 0.75 (-1.25).
        assert_eq!(
            run(&m, LoopMode::Repeat, 0.5, -1.3, false),
            [M(0), Loop, M(1), M(0), Loop, M(1)]
        );
        // Frame after frame gives the same as one large step, each marker once.
        let mut stepped = Vec::new();
        let mut head = 0.5f32;
        for _ in 0..23 {
            let to = head + 0.1;
            marker_crossings(&m, LoopMode::Repeat, 1.0, head, to, false, &mut stepped);
            head = if to >= 1.0 { to - 1.0 } else { to };
        }
        assert_eq!(stepped.len(), 7, "{stepped:?}");
    }

    #[test]
    fn ping_pong_passes_markers_both_ways_and_ends_once() {
        let m = markers(&[0.0, 0.25, 1.0]);
        // 0 → 2 (a whole cycle): 0.25, the end marker and the turn at 1, 0.25 on the way
        // back, the turn at 2, then the marker at 0 that starts the next cycle.
        assert_eq!(
            run(&m, LoopMode::PingPong, 0.0, 2.0, false),
            [M(1), M(2), Loop, M(1), Loop, M(0)]
        );
        // Backwards through the turn at 1 (head 1.5 → 0.5): 0.75 in head space is not a
        // marker; the marker at 1 (the end), the turn, then 0.25 is not reached.
        assert_eq!(run(&m, LoopMode::PingPong, 1.5, 0.5, false), [Loop, M(2)]);
    }

    #[test]
    fn huge_steps_are_bounded_and_count_every_loop() {
        let m = markers(&[0.5]);
        let count = |out: &[Crossing], c: Crossing| out.iter().filter(|x| **x == c).count();
        let out = run(&m, LoopMode::Repeat, 0.25, 100_000.0, false);
        assert_eq!(count(&out, Loop), 100_000);
        assert_eq!(count(&out, M(0)), MAX_PERIODS_PER_FRAME - 1);
        let out = run(&m, LoopMode::Repeat, 0.25, -99_999.5, false);
        // Boundaries at 0, -1, …, -99 999.
        assert_eq!(count(&out, Loop), 100_000);
        let out = run(&m, LoopMode::PingPong, 0.25, 10_000.0, false);
        assert_eq!(count(&out, Loop), 10_000);
        // Small spans give the same counts arithmetic gives.
        for (from, to) in [(0.25, 7.5), (0.75, -6.25), (0.0, -3.0), (0.5, 3.0)] {
            let out = run(&m, LoopMode::Repeat, from, to, false);
            let want = if to > from {
                to.floor() - from.floor()
            } else {
                from.ceil() - to.ceil()
            };
            assert_eq!(count(&out, Loop), want as usize, "{from} → {to}");
        }
    }
}
