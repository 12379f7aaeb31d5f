//! The wgpu kernels without an adapter: every shader validates with naga, and host and WGSL
//! struct layouts agree. (Their parity with the reference is in `backend_parity.rs`.)

use std::mem::{offset_of, size_of};

use ulag::backend::{NnJobPod, RayJobPod, SHADERS};
use ulag::sim::raycast::CameraPod;
use ulag::sim::scene::{Prim, Scene};

fn module(name: &str) -> naga::Module {
    let src = SHADERS.iter().find(|s| s.0 == name).expect("shader").1;
    naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)))
}

#[test]
fn every_shader_validates_with_naga() {
    for (name, src) in SHADERS {
        let m = module(name);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&m)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    }
}

/// (size, [(member, offset)]) of a WGSL struct, from naga's layouter.
fn wgsl_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).unwrap();
    for (h, t) in m.types.iter() {
        if t.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &t.inner {
                let _ = &layouter[h];
                return (
                    *span,
                    members
                        .iter()
                        .map(|mm| (mm.name.clone().unwrap_or_default(), mm.offset))
                        .collect(),
                );
            }
        }
    }
    panic!("struct {name} not found");
}

#[test]
fn host_and_wgsl_struct_layouts_agree() {
    let rc = module("raycast.wgsl");
    let (size, members) = wgsl_layout(&rc, "Prim");
    assert_eq!(size as usize, size_of::<Prim>());
    let off = |n: &str| members.iter().find(|m| m.0 == n).unwrap().1 as usize;
    assert_eq!(off("center"), offset_of!(Prim, center));
    assert_eq!(off("kind"), offset_of!(Prim, kind));
    assert_eq!(off("axis_x"), offset_of!(Prim, axis_x));
    assert_eq!(off("label"), offset_of!(Prim, label));
    assert_eq!(off("axis_y"), offset_of!(Prim, axis_y));
    assert_eq!(off("radius"), offset_of!(Prim, radius));
    assert_eq!(off("axis_z"), offset_of!(Prim, axis_z));
    assert_eq!(off("half"), offset_of!(Prim, half));
    let (size, members) = wgsl_layout(&rc, "Scene");
    assert_eq!(size as usize, size_of::<Scene>());
    assert_eq!(
        members.iter().find(|m| m.0 == "count").unwrap().1 as usize,
        offset_of!(Scene, count)
    );
    let (size, members) = wgsl_layout(&rc, "Camera");
    assert_eq!(size as usize, size_of::<CameraPod>());
    for (n, o) in [
        ("pos", offset_of!(CameraPod, pos)),
        ("fx", offset_of!(CameraPod, fx)),
        ("width", offset_of!(CameraPod, width)),
        ("far", offset_of!(CameraPod, far)),
    ] {
        assert_eq!(
            members.iter().find(|m| m.0 == n).unwrap().1 as usize,
            o,
            "Camera.{n}"
        );
    }
    let (size, members) = wgsl_layout(&rc, "Job");
    assert_eq!(size as usize, size_of::<RayJobPod>());
    assert_eq!(
        members.iter().find(|m| m.0 == "offset").unwrap().1 as usize,
        offset_of!(RayJobPod, offset)
    );
    let se = module("sense.wgsl");
    let (size, members) = wgsl_layout(&se, "SenseJob");
    assert_eq!(size as usize, size_of::<ulag::backend::SenseJobPod>());
    assert_eq!(
        members.iter().find(|m| m.0 == "tick").unwrap().1 as usize,
        offset_of!(ulag::backend::SenseJobPod, tick)
    );
    let (size, members) = wgsl_layout(&se, "SenseParams");
    assert_eq!(size as usize, size_of::<ulag::backend::SenseParamsPod>());
    assert_eq!(
        members.iter().find(|m| m.0 == "zero").unwrap().1 as usize,
        offset_of!(ulag::backend::SenseParamsPod, zero)
    );
    let pf = module("pf.wgsl");
    let (size, members) = wgsl_layout(&pf, "PfJob");
    assert_eq!(size as usize, size_of::<ulag::perception::pf::PfJob>());
    for (n, o) in [
        ("z", offset_of!(ulag::perception::pf::PfJob, z)),
        ("dt", offset_of!(ulag::perception::pf::PfJob, dt)),
        ("sigma", offset_of!(ulag::perception::pf::PfJob, sigma)),
        ("use_z", offset_of!(ulag::perception::pf::PfJob, use_z)),
    ] {
        assert_eq!(
            members.iter().find(|m| m.0 == n).unwrap().1 as usize,
            o,
            "PfJob.{n}"
        );
    }
    let (size, members) = wgsl_layout(&pf, "PfParams");
    assert_eq!(size as usize, size_of::<ulag::backend::PfParamsPod>());
    for (n, o) in [
        (
            "gate_sigma",
            offset_of!(ulag::backend::PfParamsPod, gate_sigma),
        ),
        ("n", offset_of!(ulag::backend::PfParamsPod, n)),
        ("zero", offset_of!(ulag::backend::PfParamsPod, zero)),
    ] {
        assert_eq!(
            members.iter().find(|m| m.0 == n).unwrap().1 as usize,
            o,
            "PfParams.{n}"
        );
    }
    let nn = module("nn.wgsl");
    // The correspondence kernel walks trees built with icp::KD_GPU_LEAF.
    let leaf = nn
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("LEAF"))
        .map(|(_, c)| &nn.global_expressions[c.init])
        .expect("nn.wgsl: const LEAF");
    assert!(
        matches!(leaf, naga::Expression::Literal(naga::Literal::U32(v)) if *v as usize == ulag::perception::icp::KD_GPU_LEAF),
        "nn.wgsl LEAF {leaf:?} vs icp::KD_GPU_LEAF {}",
        ulag::perception::icp::KD_GPU_LEAF
    );
    let (size, members) = wgsl_layout(&nn, "NnJob");
    assert_eq!(size as usize, size_of::<NnJobPod>());
    for (n, o) in [
        ("max_d2", offset_of!(NnJobPod, max_d2)),
        ("zero", offset_of!(NnJobPod, zero)),
        ("node_offset", offset_of!(NnJobPod, node_offset)),
    ] {
        assert_eq!(
            members.iter().find(|m| m.0 == n).unwrap().1 as usize,
            o,
            "NnJob.{n}"
        );
    }
}
