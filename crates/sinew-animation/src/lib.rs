//! glTF 2.0 animation for sinew: sampling clips to the spec, playback, blending, crossfades.
//!
//! Three layers, each usable alone:
//!
//! * [`sampler`]: the core. [`RuntimeClip`] (an [`sinew_scene::AnimationClip`] validated and
//!   laid out for sampling, built once per clip) samples STEP, LINEAR and CUBICSPLINE
//!   channels (glTF 2.0 §3.11 "Animations", Appendix C) at a time into plain output slices,
//!   with a per-instance [`SamplingCursor`] that makes forward (or backward) playback O(1)
//!   amortized and random seeks a binary search. No ECS.
//! * [`player`]: [`AnimationPlayer`], a component with playback controls (play by index or
//!   name, pause, resume, seek, speed including negative, [`LoopMode`]s, finished query),
//!   weighted blending, crossfades and additive layers.
//! * [`system`]: [`animate`], the system that binds, advances and samples every player (in
//!   parallel with rayon) and writes `Transform` / `MorphWeights`. Run it before transform
//!   propagation.
//!
//! On top, for games: [`Mask`] (a clip or layer on part of the skeleton), [`events`]
//! ([`AnimationEvent`]s: started, finished, looped, crossfade completed, markers crossed),
//! [`root_motion`] (the root's movement taken out of the pose into a [`RootMotion`] delta)
//! and [`ik`] (two-bone and aim IK jobs, and [`ik::solve_ik`], the step to run between
//! transform propagation and skinning). None of them costs anything to a player that does
//! not use them beyond a test or two per frame.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod error;
pub mod events;
pub mod ik;
mod mask;
pub mod player;
pub mod root_motion;
pub mod sampler;
pub mod system;

pub use error::AnimationError;
pub use events::{collect_events, AnimationEvent, PlayerEvent};
pub use mask::Mask;
pub use player::{
    apply_delta, runtime_clips, AdditiveReference, AnimationPlayer, LoopMode, PlayingClip,
};
pub use root_motion::{RootMotion, RootMotionSettings};
pub use sampler::{slerp, RuntimeClip, SamplingCursor, WeightTarget};
pub use system::animate;
