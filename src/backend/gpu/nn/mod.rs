//! The ICP correspondence kernel, `shaders/nn.wgsl`: its pipeline, bindings and buffers, the
//! k-d layouts of the reference clouds it keeps between calls (`tree.rs`), and its host side —
//! lay out each job's queries and its reference's tree, dispatch one invocation per query
//! point, unpack (index, squared distance) or `kdtree::NO_MATCH`.

mod tree;

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::device::Context;
use super::plumbing::{bind_jobs, storage, x_groups, Grow, Program};
use crate::backend::NnJob;
use crate::error::Result;
use crate::perception::kdtree::NO_MATCH;
use tree::{KdLayout, KdLayouts};

/// The kernel's source.
const SOURCE: &str = include_str!("../../../../shaders/nn.wgsl");

/// Bindings: points, jobs, out index, out squared distance, k-d node records.
const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
    storage(0, true),
    storage(1, true),
    storage(2, false),
    storage(3, false),
    storage(4, true),
];

/// The correspondence kernel's per-job record (layout matches `NnJob` in nn.wgsl): where the
/// job's queries, reference points, results and node records start, how many, and the search
/// radius (m², world frame).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
struct NnJobPod {
    /// The job's first query point in the packed points, and how many.
    query_offset: u32,
    query_len: u32,
    /// The job's first reference point (in k-d order) in the packed points, and how many.
    ref_offset: u32,
    ref_len: u32,
    /// The job's first result (one per query point).
    out_offset: u32,
    /// Squared search radius (m², world frame).
    max_d2: f32,
    /// Always 0 (blocks multiply-add contraction in the kernel).
    zero: u32,
    /// First k-d node record of the job's reference (one per reference point).
    node_offset: u32,
}

/// The correspondence kernel: its pipeline, the buffers it reuses (they only grow) and the
/// layouts of the reference clouds the last call searched.
pub(super) struct Nn {
    program: Program,
    points: Grow,
    jobs: Grow,
    index: Grow,
    d2: Grow,
    nodes: Grow,
    staging: Grow,
    layouts: KdLayouts,
}

/// `buf` cut into consecutive slices of the given lengths.
fn split_lens<T>(mut buf: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for n in lens {
        let (part, rest) = buf.split_at_mut(n);
        out.push(part);
        buf = rest;
    }
    out
}

/// The jobs laid out for the kernel: each job's queries, then its reference in k-d tree order
/// (each reference point tagged with its index, as bits); node records per reference point.
struct Packed {
    pods: Vec<NnJobPod>,
    points: Vec<[f32; 4]>,
    nodes: Vec<[[f32; 4]; 2]>,
    /// Query points of all jobs (one result each).
    out_total: u32,
}

/// Each job's record: offsets into the packed points, results and node records.
fn job_records(jobs: &[NnJob<'_>]) -> (Vec<NnJobPod>, u32, u32, u32) {
    let mut pods = Vec::with_capacity(jobs.len());
    let (mut total, mut out_total, mut node_total) = (0u32, 0u32, 0u32);
    for j in jobs {
        let (q, r) = (j.query.len() as u32, j.reference.len() as u32);
        pods.push(NnJobPod {
            query_offset: total,
            query_len: q,
            ref_offset: total + q,
            ref_len: r,
            out_offset: out_total,
            max_d2: j.max_d2,
            zero: 0,
            node_offset: node_total,
        });
        total += q + r;
        out_total += q;
        node_total += r;
    }
    (pods, total, out_total, node_total)
}

/// Pack `jobs`, whose references' layouts `layouts` holds.
fn pack(jobs: &[NnJob<'_>], layouts: &KdLayouts) -> Packed {
    let trees: Vec<Option<&KdLayout>> = jobs.iter().map(|j| layouts.get(j.reference)).collect();
    let (pods, total, out_total, node_total) = job_records(jobs);
    // Points and node records, filled per job in parallel.
    let mut points = vec![[0.0f32; 4]; total as usize];
    let mut nodes = vec![[[0.0f32; 4]; 2]; node_total as usize];
    split_lens(
        &mut points,
        jobs.iter().map(|j| j.query.len() + j.reference.len()),
    )
    .into_par_iter()
    .zip(split_lens(
        &mut nodes,
        jobs.iter().map(|j| j.reference.len()),
    ))
    .zip(jobs)
    .zip(&trees)
    .for_each(|(((pts, nds), j), t)| {
        let (q, r) = pts.split_at_mut(j.query.len());
        for (o, p) in q.iter_mut().zip(j.query) {
            *o = [p[0], p[1], p[2], 0.0];
        }
        if let Some(t) = t {
            r.copy_from_slice(&t.points);
            nds.copy_from_slice(&t.nodes);
        }
    });
    Packed {
        pods,
        points,
        nodes,
        out_total,
    }
}

/// Each job's correspondences from the read-back indices (`u32::MAX`: none) and squared
/// distances.
fn unpack(pods: &[NnJobPod], idx: &[u32], d2: &[f32]) -> Vec<Vec<(u32, f32)>> {
    pods.iter()
        .map(|p| {
            (p.out_offset as usize..(p.out_offset + p.query_len) as usize)
                .map(|i| {
                    if idx[i] == u32::MAX {
                        NO_MATCH
                    } else {
                        (idx[i], d2[i])
                    }
                })
                .collect()
        })
        .collect()
}

impl Nn {
    pub fn new(device: &wgpu::Device) -> Self {
        Self {
            program: Program::main(device, "nn.wgsl", SOURCE, &LAYOUT),
            points: Grow::input("points"),
            jobs: Grow::input("nn jobs"),
            index: Grow::output("nn index"),
            d2: Grow::output("nn d2"),
            nodes: Grow::input("nn k-d nodes"),
            staging: Grow::staging("nn staging"),
            layouts: KdLayouts::default(),
        }
    }

    /// Search every job, in groups whose points fit one binding; the correspondences in job
    /// order.
    pub fn run(&mut self, ctx: &Context, jobs: &[NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        let references: Vec<&[[f32; 3]]> = jobs.iter().map(|j| j.reference).collect();
        self.layouts.renew(&references);
        // Points take 16 bytes per query and reference point, node records 32 per reference
        // point: both bindings stay under the limit.
        let items = |j: &NnJob<'_>| (j.query.len() + j.reference.len()).max(2 * j.reference.len());
        let mut out = Vec::with_capacity(jobs.len());
        for r in ctx.pixel_groups(jobs.iter().map(items)) {
            let packed = pack(&jobs[r.clone()], &self.layouts);
            if packed.out_total == 0 {
                out.extend(r.map(|_| Vec::new()));
                continue;
            }
            let data = self.dispatch(ctx, &packed)?;
            out.extend(unpack(
                &packed.pods,
                bytemuck::cast_slice(&data[0]),
                bytemuck::cast_slice(&data[1]),
            ));
        }
        Ok(out)
    }

    /// Drop the kept layouts.
    pub fn clear_layouts(&mut self) {
        self.layouts.clear();
    }

    /// Upload, run the kernel over every packed job, read back indices and squared distances.
    fn dispatch(&mut self, ctx: &Context, packed: &Packed) -> Result<Vec<Vec<u8>>> {
        let pods = &packed.pods;
        let pbuf = ctx.upload(&mut self.points, bytemuck::cast_slice(&packed.points));
        let jbuf = ctx.upload(&mut self.jobs, bytemuck::cast_slice(pods));
        let nbuf = ctx.upload(&mut self.nodes, bytemuck::cast_slice(&packed.nodes));
        let out_bytes = packed.out_total as u64 * 4;
        let ibuf = self.index.get(&ctx.device, out_bytes).clone();
        let dbuf = self.d2.get(&ctx.device, out_bytes).clone();
        let mut enc = ctx.encoder("nn");
        ctx.record_jobs(&mut enc, (&self.program, 0), pods.len(), |r| {
            let most_queries = pods[r.clone()].iter().map(|p| p.query_len).max();
            let groups_x = x_groups(most_queries.unwrap_or(0))?;
            Ok((
                vec![
                    pbuf.as_entire_binding(),
                    bind_jobs(&jbuf, &r, std::mem::size_of::<NnJobPod>()),
                    ibuf.as_entire_binding(),
                    dbuf.as_entire_binding(),
                    nbuf.as_entire_binding(),
                ],
                (groups_x, r.len() as u32, 1),
            ))
        })?;
        let parts = [(&ibuf, out_bytes), (&dbuf, out_bytes)];
        ctx.submit_and_read(&mut self.staging, enc, &parts)
    }
}

#[cfg(test)]
mod tests {
    use super::super::wgsl::{const_u32, layout_agrees, module};
    use super::*;

    #[test]
    fn the_shader_validates_and_walks_trees_of_the_hosts_leaf_size() {
        let m = module("nn.wgsl", SOURCE);
        assert_eq!(const_u32(&m, "LEAF"), tree::LEAF as u32, "nn.wgsl: LEAF");
    }

    #[test]
    fn host_and_wgsl_struct_layouts_agree() {
        let m = module("nn.wgsl", SOURCE);
        layout_agrees!(
            &m,
            "NnJob",
            NnJobPod {
                query_offset,
                query_len,
                ref_offset,
                ref_len,
                out_offset,
                max_d2,
                zero,
                node_offset
            }
        );
    }
}
