//! Host side of the ICP correspondence search, `shaders/nn.wgsl`: lay out each job's queries
//! and its reference as a k-d tree (`kdtree::kd_gpu_layout`), dispatch one invocation per query
//! point, unpack (index, squared distance) or `kdtree::NO_MATCH`.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::buffers::{bind_jobs, x_groups};
use super::device::storage;
use super::GpuBackend;
use crate::backend::NnJob;
use crate::error::Result;
use crate::perception::kdtree::{kd_gpu_layout, KdGpuLayout, NO_MATCH};

/// The kernel's source.
pub(super) const SOURCE: &str = include_str!("../../../shaders/nn.wgsl");

/// Bindings: points, jobs, out index, out squared distance, k-d node records.
pub(super) const LAYOUT: [wgpu::BindGroupLayoutEntry; 5] = [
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
pub struct NnJobPod {
    pub query_offset: u32,
    pub query_len: u32,
    pub ref_offset: u32,
    pub ref_len: u32,
    pub out_offset: u32,
    pub max_d2: f32,
    /// Always 0 (blocks multiply-add contraction in the kernel).
    pub zero: u32,
    /// First k-d node record of the job's reference (one per reference point).
    pub node_offset: u32,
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

fn pack(jobs: &[NnJob<'_>]) -> Packed {
    let trees: Vec<Option<Arc<KdGpuLayout>>> = jobs
        .par_iter()
        .map(|j| (!j.reference.is_empty()).then(|| kd_gpu_layout(j.reference)))
        .collect();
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

impl GpuBackend {
    /// Search `jobs` (whose points fit one binding) in one submission.
    pub(super) fn nn_chunk(&self, jobs: &[NnJob<'_>]) -> Result<Vec<Vec<(u32, f32)>>> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let packed = pack(jobs);
        if packed.out_total == 0 {
            return Ok(jobs.iter().map(|_| Vec::new()).collect());
        }
        let data = self.nn_dispatch(&packed)?;
        Ok(unpack(
            &packed.pods,
            bytemuck::cast_slice(&data[0]),
            bytemuck::cast_slice(&data[1]),
        ))
    }

    /// Upload, run the kernel over every packed job, read back indices and squared distances.
    fn nn_dispatch(&self, packed: &Packed) -> Result<Vec<Vec<u8>>> {
        let (ctx, pods) = (&self.ctx, &packed.pods);
        let mut bufs = self.lock_buffers()?;
        let bufs = &mut *bufs;
        let pbuf = ctx.upload(&mut bufs.points, bytemuck::cast_slice(&packed.points));
        let jbuf = ctx.upload(&mut bufs.nn_jobs, bytemuck::cast_slice(pods));
        let nbuf = ctx.upload(&mut bufs.nn_nodes, bytemuck::cast_slice(&packed.nodes));
        let out_bytes = packed.out_total as u64 * 4;
        let ibuf = bufs.nn_index.get(&ctx.device, out_bytes).clone();
        let dbuf = bufs.nn_d2.get(&ctx.device, out_bytes).clone();
        let mut enc = ctx.encoder("nn");
        let k = &self.kernels.nn;
        ctx.record_jobs(&mut enc, &k.pipeline, &k.layout, pods.len(), |r| {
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
        ctx.submit_and_read(bufs, enc, &[(&ibuf, out_bytes), (&dbuf, out_bytes)])
    }
}
