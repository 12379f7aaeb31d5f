//! The wgpu kernels without an adapter: every shader validates with naga, and host and WGSL
//! struct layouts agree. (Their parity with the reference is in `backend_parity.rs`.)

use std::mem::{offset_of, size_of};

use ulag::backend::{NnJobPod, RayJobPod, SHADERS};
use ulag::sim::raycast::CameraPod;
use ulag::sim::scene::{kind, Label, Prim, Scene};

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

/// The value of the module-scope `const NAME: u32` of `file`, from the parsed module.
fn const_u32(file: &str, name: &str) -> u32 {
    let m = module(file);
    let init = m
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .map(|(_, c)| &m.global_expressions[c.init])
        .unwrap_or_else(|| panic!("{file}: no const {name}"));
    match init {
        naga::Expression::Literal(naga::Literal::U32(v)) => *v,
        other => panic!("{file}: const {name} is {other:?}, not a u32 literal"),
    }
}

/// Constants the kernels share with the host, read from the parsed WGSL and compared with
/// the Rust definitions.
#[test]
fn shared_constants_agree_with_rust() {
    let shared: [(&str, &str, u32); 9] = [
        // The correspondence kernel walks trees built with kdtree::KD_GPU_LEAF.
        (
            "nn.wgsl",
            "LEAF",
            ulag::perception::kdtree::KD_GPU_LEAF as u32,
        ),
        ("raycast.wgsl", "KIND_BOX", kind::BOX),
        ("raycast.wgsl", "KIND_CAPSULE", kind::CAPSULE),
        ("raycast.wgsl", "KIND_CYLINDER", kind::CYLINDER),
        ("raycast.wgsl", "BACKGROUND", Label::Background as u32),
        ("sense.wgsl", "CUBE", Label::Cube as u32),
        ("sense.wgsl", "BACKGROUND", Label::Background as u32),
        // The PF kernels hold up to PMAX particles per job in workgroup memory.
        ("pf.wgsl", "PMAX", *ulag::config::PF_PARTICLES.end()),
        // pf.wgsl's update workgroup holds four particle slots per invocation.
        ("pf.wgsl", "WG", *ulag::config::PF_PARTICLES.end() / 4),
    ];
    for (file, name, rust) in shared {
        assert_eq!(const_u32(file, name), rust, "{file}: const {name} vs Rust");
    }
    // The kernel's own rule: four particle slots per invocation fill PMAX.
    assert_eq!(
        4 * const_u32("pf.wgsl", "WG"),
        const_u32("pf.wgsl", "PMAX"),
        "pf.wgsl: PMAX vs 4 × WG"
    );
}

/// The kernels name the kinds, not their numbers: no bare `p.kind == <literal>`.
#[test]
fn raycast_dispatches_on_named_kinds() {
    let src = SHADERS.iter().find(|s| s.0 == "raycast.wgsl").unwrap().1;
    for (i, _) in src.match_indices("p.kind ==") {
        let rest = src[i + "p.kind ==".len()..].trim_start();
        assert!(
            rest.starts_with("KIND_"),
            "raycast.wgsl compares p.kind with a literal: {}",
            &rest[..rest.len().min(20)]
        );
    }
    assert_eq!(src.matches("p.kind == KIND_").count(), 3);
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
