//! One episode's camera stream inside the pipeline: the frames captured in each control tick,
//! the queue of frames in flight, their delivery after their latency, and the statistics of
//! the frames captured after the trigger.
//!
//! A frame captured at t_j (s) shows the world at the start of tick ⌊t_j/Δt⌋ (the robot's
//! joints and opening and the cube's pose then are kept with it, a [`View`]) and reaches the
//! pipeline at the start of tick ⌈a_j/Δt⌉, a_j its arrival: its age when delivered is that
//! tick's start minus t_j. A frame is rendered from its view only when it is delivered and
//! something consumes it, so a frame nothing reads costs nothing but its view.

use std::collections::VecDeque;

use crate::sim::robot::JointVec;
use crate::sim::scene::CubePose;
use crate::sim::stream::{FrameStream, Frames, StreamFrame};

/// What a capture shows: the robot and the cube at the start of its tick (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The tick (its start is the instant shown; it also keys the sensor's draws).
    pub tick: u32,
    /// Joint angles (rad) and pad opening (m).
    pub q: JointVec,
    pub width: f64,
    pub cube: CubePose,
}

/// A frame captured and not dropped, waiting for its arrival.
#[derive(Debug, Clone, Copy)]
pub struct InFlight {
    pub frame: StreamFrame,
    pub view: View,
    /// The tick it reaches the pipeline.
    pub delivery_tick: u32,
    /// Captured after the trigger fired.
    pub after_trigger: bool,
    /// The first frame captured after the trigger that is not dropped.
    pub first_after_trigger: bool,
}

/// The frames captured after the trigger (for `episodes.csv`): counts, and the drawn
/// latencies and delivery ages (ms) of the delivered ones.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameStats {
    pub delivered: u32,
    pub dropped: u32,
    pub latency_ms_sum: f64,
    pub latency_ms_max: f64,
    pub age_ms_sum: f64,
}

impl FrameStats {
    /// The mean drawn latency (ms) of the delivered frames, `None` without one.
    pub fn latency_ms_mean(&self) -> Option<f64> {
        (self.delivered > 0).then(|| self.latency_ms_sum / self.delivered as f64)
    }

    /// The largest drawn latency (ms) of the delivered frames, `None` without one.
    pub fn latency_ms_max(&self) -> Option<f64> {
        (self.delivered > 0).then_some(self.latency_ms_max)
    }

    /// The mean age (ms) of the delivered frames when delivered, `None` without one.
    pub fn age_ms_mean(&self) -> Option<f64> {
        (self.delivered > 0).then(|| self.age_ms_sum / self.delivered as f64)
    }
}

/// The camera stream of one episode, as the pipeline steps it.
#[derive(Debug, Clone)]
pub struct StreamState {
    frames: Frames,
    /// The next frame to be captured.
    next: StreamFrame,
    /// Control period Δt (s).
    dt_s: f64,
    pending: VecDeque<InFlight>,
    /// A frame captured after the trigger has been kept (not dropped).
    seen_after_trigger: bool,
    /// The tick the first frame reached the pipeline.
    pub first_arrival_tick: Option<u32>,
    pub stats: FrameStats,
    /// The newest frame delivered in the current tick: its index and age (ms), for traces.
    pub delivered_now: Option<(u32, f64)>,
}

impl StreamState {
    /// The state of `stream` before its first frame, for a control period of `dt_s` (s).
    pub fn new(stream: &FrameStream, dt_s: f64) -> Self {
        let mut frames = stream.frames();
        let next = frames.next().expect("a stream has a first frame");
        Self {
            frames,
            next,
            dt_s,
            pending: VecDeque::new(),
            seen_after_trigger: false,
            first_arrival_tick: None,
            stats: FrameStats::default(),
            delivered_now: None,
        }
    }

    /// The tick a time `t_s` (s) falls in.
    fn tick_of(&self, t_s: f64) -> u32 {
        (t_s / self.dt_s + 1e-9).floor() as u32
    }

    /// Capture the frames due by `tick` (normally at most one), each showing `view`: a
    /// dropped frame is only counted (if captured after the trigger, whose tick `after` is
    /// if it fired), a kept one joins the queue.
    pub fn capture(&mut self, view: View, after: Option<u32>) {
        let tick = view.tick;
        while self.tick_of(self.next.capture_s) <= tick {
            let frame = self.next;
            self.next = match self.frames.next() {
                Some(f) => f,
                None => break,
            };
            let after_trigger = after.is_some_and(|t| tick > t);
            let Some(arrival_s) = frame.arrival_s else {
                if after_trigger {
                    self.stats.dropped += 1;
                }
                continue;
            };
            let first = after_trigger && !self.seen_after_trigger;
            self.seen_after_trigger |= after_trigger;
            let delivery_tick = ((arrival_s / self.dt_s - 1e-9).ceil().max(0.0) as u32).max(tick);
            self.pending.push_back(InFlight {
                frame,
                view,
                delivery_tick,
                after_trigger,
                first_after_trigger: first,
            });
        }
    }

    /// The frames that reach the pipeline at the start of `tick`, in capture order, their
    /// arrival counted (the statistics count those captured after the trigger).
    pub fn deliver(&mut self, tick: u32) -> Vec<InFlight> {
        self.delivered_now = None;
        let mut out = Vec::new();
        while self
            .pending
            .front()
            .is_some_and(|f| f.delivery_tick <= tick)
        {
            let f = self.pending.pop_front().expect("a front frame");
            let age_ms = (tick as f64 * self.dt_s - f.frame.capture_s) * 1000.0;
            self.first_arrival_tick.get_or_insert(tick);
            self.delivered_now = Some((f.frame.index, age_ms));
            if f.after_trigger {
                let s = &mut self.stats;
                let latency_ms = f.frame.latency_s * 1000.0;
                s.delivered += 1;
                s.latency_ms_sum += latency_ms;
                s.latency_ms_max = s.latency_ms_max.max(latency_ms);
                s.age_ms_sum += age_ms;
            }
            out.push(f);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::stream::LatencySpec;

    fn state(latency: &str, drop_prob: f64) -> StreamState {
        let s = FrameStream {
            period_s: 1.0 / 30.0,
            latency: LatencySpec::parse(latency).unwrap(),
            drop_prob,
            hold_prob: 0.0,
            seed_base: 0,
            seed: 7,
        };
        StreamState::new(&s, 0.01)
    }

    fn view(tick: u32) -> View {
        View {
            tick,
            q: [0.0; 7],
            width: 0.08,
            cube: CubePose {
                center: nalgebra::Vector3::new(0.0, 0.0, 0.02),
                yaw: tick as f64,
            },
        }
    }

    #[test]
    fn frames_are_delivered_once_in_order_at_their_tick_with_the_view_of_their_capture() {
        let mut s = state("lognormal:100:0.5", 0.1);
        let mut delivered = Vec::new();
        for tick in 0..3_000 {
            s.capture(view(tick), (tick > 1_000).then_some(1_000));
            for f in s.deliver(tick) {
                let arrival = f.frame.arrival_s.unwrap();
                // Reached at the first tick starting at or after its arrival.
                assert!(tick as f64 * 0.01 >= arrival - 1e-9, "{f:?} at {tick}");
                assert!((tick as f64 - 1.0) * 0.01 < arrival, "{f:?} at {tick}");
                // Showing the world of the tick it was captured in.
                assert_eq!(
                    f.view,
                    view((f.frame.capture_s / 0.01 + 1e-9).floor() as u32)
                );
                assert_eq!(f.after_trigger, f.view.tick > 1_000);
                delivered.push(f);
            }
        }
        let idx: Vec<u32> = delivered.iter().map(|f| f.frame.index).collect();
        assert!(idx.windows(2).all(|w| w[0] < w[1]), "in capture order");
        let all = *idx.last().unwrap() as usize + 1;
        let dropped = all - delivered.len();
        assert!(
            (60..140).contains(&dropped),
            "{dropped} of {all} dropped at 10 %"
        );
        let firsts: Vec<_> = delivered.iter().filter(|f| f.first_after_trigger).collect();
        assert_eq!(firsts.len(), 1);
        assert!(delivered
            .iter()
            .all(|f| f.frame.index >= firsts[0].frame.index || !f.after_trigger));
        let st = s.stats;
        let after = delivered.iter().filter(|f| f.after_trigger).count() as u32;
        assert_eq!(st.delivered, after);
        assert!(st.dropped > 30, "{st:?}");
        assert!(st.age_ms_mean().unwrap() >= st.latency_ms_mean().unwrap());
    }
}
