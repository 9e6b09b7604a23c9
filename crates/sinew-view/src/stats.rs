//! Frame times for the panel and the summary printed at exit: the mean of each stage over
//! the last frames, and over the whole run.

use std::collections::VecDeque;
use std::time::Duration;

use crate::scene::StageTimes;

/// Frames the panel's figures average over (about half a second at 60 a second).
const WINDOW: usize = 30;

/// One frame's times: the three stages, the three parts of the draw and the whole frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTimes {
    /// Animate, propagate and skin.
    pub stages: [Duration; 3],
    /// The draw, in three parts: the scene's vertices gathered and its render pass recorded
    /// (`sinew-render`); the panel laid out, tessellated and recorded (egui); the submission
    /// and the present, which waits for a free swap chain image, so for the device to finish
    /// an earlier frame (on lavapipe, its rasterizer threads on the CPU).
    pub draw: [Duration; 3],
    /// From this frame's start to the next's.
    pub frame: Duration,
}

impl FrameTimes {
    /// The stages of `stages` with the draw's parts and whole-frame times.
    pub fn new(stages: StageTimes, draw: [Duration; 3], frame: Duration) -> Self {
        Self {
            stages: [stages.animate, stages.propagate, stages.skin],
            draw,
            frame,
        }
    }
}

/// Mean frame times in milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Means {
    /// Animate, propagate, skin.
    pub stages: [f64; 3],
    /// The draw's parts: scene, panel, submit and present.
    pub draw: [f64; 3],
    /// The whole frame.
    pub frame: f64,
    /// Frames a second: 1000 / `frame`.
    pub fps: f64,
    /// Frames averaged.
    pub frames: usize,
}

/// The last frames' times and the run's totals.
#[derive(Debug, Default)]
pub struct Stats {
    recent: VecDeque<FrameTimes>,
    total: FrameTimes,
    frames: usize,
}

impl Stats {
    /// Adds a frame.
    pub fn push(&mut self, times: FrameTimes) {
        if self.recent.len() == WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back(times);
        for (total, t) in self.total.stages.iter_mut().zip(times.stages) {
            *total += t;
        }
        for (total, t) in self.total.draw.iter_mut().zip(times.draw) {
            *total += t;
        }
        self.total.frame += times.frame;
        self.frames += 1;
    }

    /// Forgets every frame (after a change that makes earlier figures meaningless: another
    /// file, back end or crowd).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// The means over the last frames (the panel's figures).
    pub fn recent(&self) -> Means {
        let mut sum = FrameTimes::default();
        for t in &self.recent {
            for (s, x) in sum.stages.iter_mut().zip(t.stages) {
                *s += x;
            }
            for (s, x) in sum.draw.iter_mut().zip(t.draw) {
                *s += x;
            }
            sum.frame += t.frame;
        }
        means(&sum, self.recent.len())
    }

    /// The means over every frame since the last [`clear`](Self::clear).
    pub fn total(&self) -> Means {
        means(&self.total, self.frames)
    }
}

fn means(sum: &FrameTimes, frames: usize) -> Means {
    if frames == 0 {
        return Means::default();
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / frames as f64;
    let frame = ms(sum.frame);
    Means {
        stages: sum.stages.map(ms),
        draw: sum.draw.map(ms),
        frame,
        fps: if frame > 0.0 { 1e3 / frame } else { 0.0 },
        frames,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(ms: u64) -> FrameTimes {
        let d = Duration::from_millis(ms);
        FrameTimes {
            stages: [d, d * 2, d * 3],
            draw: [d * 4, d, d * 2],
            frame: d * 10,
        }
    }

    #[test]
    fn means_over_the_window_and_the_run() {
        let mut stats = Stats::default();
        assert_eq!(stats.recent(), Means::default());
        for _ in 0..WINDOW {
            stats.push(frame(1));
        }
        for _ in 0..WINDOW {
            stats.push(frame(3));
        }
        let recent = stats.recent();
        assert_eq!(recent.frames, WINDOW);
        assert!((recent.stages[2] - 9.0).abs() < 1e-9);
        assert!((recent.fps - 1e3 / 30.0).abs() < 1e-9);
        let total = stats.total();
        assert_eq!(total.frames, 2 * WINDOW);
        assert!((total.draw[0] - 8.0).abs() < 1e-9);
        assert!((total.draw[2] - 4.0).abs() < 1e-9);
        assert!((total.frame - 20.0).abs() < 1e-9);
        stats.clear();
        assert_eq!(stats.total().frames, 0);
    }
}
