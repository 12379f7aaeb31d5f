//! Counter-based random numbers keyed by (seed, episode, tick, stream).
//!
//! Every random draw in the simulator is a pure function of its key and a per-draw counter,
//! so results do not depend on thread count, batch order or which backend runs a stage. The
//! generator is the `pcg4d` hash of Jarzynski & Olano ("Hash Functions for GPU Rendering",
//! JCGT 2020), which uses only 32-bit integer multiply, add, xor and shift and therefore has
//! a bit-identical WGSL twin.

/// Named random streams. Each random effect draws from its own stream so that switching one
/// effect off (e.g. the `clean` sensor profile) does not change the draws of another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Stream {
    /// Initial cube position and yaw.
    CubeInit = 1,
    /// Direction of the in-plane teleport at the trigger.
    ShiftDirection = 2,
    /// Per-pixel depth noise.
    DepthNoise = 3,
    /// Per-pixel invalid-depth dropouts.
    InvalidPixel = 4,
    /// Per-pixel segmentation errors at the cube's silhouette.
    Segmentation = 5,
    /// Whole-frame dropouts.
    FrameDropout = 6,
    /// Particle-filter process noise.
    PfPredict = 7,
    /// Particle-filter systematic-resampling offset.
    PfResample = 8,
    /// Particle-filter (re-)seeding around a measurement.
    PfReseed = 9,
    /// Particle-filter initialisation at the plan capture.
    PfInit = 10,
    /// The camera stream's phase: the first frame's capture time (keyed by frame 0).
    FramePhase = 11,
    /// A stream frame's latency (keyed by the frame index).
    FrameLatency = 12,
    /// Whether a stream frame keeps the previous frame's latency.
    FrameHold = 13,
    /// Whether a stream frame never arrives.
    FrameDrop = 14,
    /// The conveyor's direction (keyed by the seeds alone, tick 0).
    ConveyorDirection = 15,
    /// The constant-velocity particle filter's initial particle velocities (`uar-pf-cv`).
    PfCvVelocity = 20,
    /// The constant-velocity particle filter's process noise (`uar-pf-cv`).
    PfCvPredict = 21,
}

/// One step of the pcg4d hash: four 32-bit lanes in, four out.
#[inline(always)]
pub fn pcg4d(mut v: [u32; 4]) -> [u32; 4] {
    for x in v.iter_mut() {
        *x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
    }
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
    for x in v.iter_mut() {
        *x ^= *x >> 16;
    }
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
    v
}

/// A random stream for one (seed, episode, tick, stream) key. Draw `i` of the stream is
/// `pcg4d(key ^ [i, 0, 0, 0])`, hashed once more, so draws are independent of each other
/// and of the order in which they are taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterRng {
    key: [u32; 4],
}

impl CounterRng {
    /// The stream for a key. `seed` is the run's seed base, `episode` the episode's seed
    /// index, `tick` the control tick (0 for draws made before the first tick).
    pub fn new(seed: u32, episode: u32, tick: u32, stream: Stream) -> Self {
        Self {
            key: pcg4d([seed, episode, tick, stream as u32]),
        }
    }

    /// The raw 4×32 bits of draw `counter`.
    #[inline(always)]
    pub fn bits(&self, counter: u32) -> [u32; 4] {
        pcg4d([self.key[0] ^ counter, self.key[1], self.key[2], self.key[3]])
    }

    /// A uniform draw in [0, 1) with 24 bits of resolution (exact in f32).
    #[inline]
    pub fn uniform(&self, counter: u32) -> f32 {
        unit_f32(self.bits(counter)[0])
    }

    /// Two uniform draws in [0, 1) from one counter.
    #[inline]
    pub fn uniform2(&self, counter: u32) -> [f32; 2] {
        let b = self.bits(counter);
        [unit_f32(b[0]), unit_f32(b[1])]
    }

    /// A standard normal draw (Box–Muller on lanes 2 and 3 of draw `counter`), with the
    /// reproducible `ln` and `cos` of [`crate::sim::fastmath`] so that the WGSL twin
    /// (`shaders/fastmath.wgsl`) draws the same bits.
    #[inline(always)]
    pub fn normal(&self, counter: u32) -> f32 {
        let b = self.bits(counter);
        // u1 in (0, 1] so that ln(u1) is finite.
        let u1 = 1.0 - unit_f32(b[2]);
        let u2 = unit_f32(b[3]);
        (-2.0 * crate::sim::fastmath::ln(u1)).sqrt() * crate::sim::fastmath::cos_turns(u2)
    }

    /// [`CounterRng::normal`] of each of [`LANES`] counters, bit for bit, written as one
    /// straight-line loop over the lanes so that the compiler can run the lanes in SIMD
    /// registers (the same operations in the same order per lane, never fused).
    #[inline]
    pub fn normals(&self, counters: &[u32; LANES]) -> [f32; LANES] {
        let mut out = [0.0f32; LANES];
        for (o, &c) in out.iter_mut().zip(counters) {
            *o = self.normal(c);
        }
        out
    }

    /// `f(i, normal(i))` for each counter i in 0..n, in order, the draws taken [`LANES`] at a
    /// time by [`CounterRng::normals`].
    #[inline]
    pub fn normals_each(&self, n: usize, mut f: impl FnMut(usize, f32)) {
        for start in (0..n).step_by(LANES) {
            let counters: [u32; LANES] = std::array::from_fn(|k| (start + k) as u32);
            let z = self.normals(&counters);
            for (k, &z) in z.iter().enumerate().take(n - start) {
                f(start + k, z);
            }
        }
    }
}

/// How many draws [`CounterRng::normals`] takes at once.
pub const LANES: usize = 8;

/// Map 32 random bits to [0, 1) using the top 24 bits.
#[inline(always)]
pub fn unit_f32(bits: u32) -> f32 {
    (bits >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_depend_on_every_key_component() {
        let base = CounterRng::new(1, 2, 3, Stream::DepthNoise).bits(4);
        assert_ne!(base, CounterRng::new(0, 2, 3, Stream::DepthNoise).bits(4));
        assert_ne!(base, CounterRng::new(1, 0, 3, Stream::DepthNoise).bits(4));
        assert_ne!(base, CounterRng::new(1, 2, 0, Stream::DepthNoise).bits(4));
        assert_ne!(base, CounterRng::new(1, 2, 3, Stream::Segmentation).bits(4));
        assert_ne!(base, CounterRng::new(1, 2, 3, Stream::DepthNoise).bits(5));
        assert_eq!(base, CounterRng::new(1, 2, 3, Stream::DepthNoise).bits(4));
    }

    #[test]
    fn uniform_and_normal_moments() {
        let rng = CounterRng::new(7, 0, 0, Stream::DepthNoise);
        let n = 200_000u32;
        let (mut su, mut sn, mut sn2) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            let u = rng.uniform(i);
            assert!((0.0..1.0).contains(&u));
            su += u as f64;
            let z = rng.normal(i) as f64;
            assert!(z.is_finite());
            sn += z;
            sn2 += z * z;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.005, "uniform mean {}", su / n);
        assert!((sn / n).abs() < 0.01, "normal mean {}", sn / n);
        assert!((sn2 / n - 1.0).abs() < 0.02, "normal variance {}", sn2 / n);
    }
}
