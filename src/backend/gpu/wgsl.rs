//! WGSL checks for the kernels' unit tests, with naga (no adapter needed): parse and validate
//! a kernel's source, read its module-scope constants, and compare a WGSL struct's layout
//! (size and member offsets, by naga's layouter) with its host mirror.

/// The parsed module of the WGSL `src` (named `name` in messages), validated with every
/// validation flag and no optional capability.
pub(super) fn module(name: &str, src: &str) -> naga::Module {
    let m = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&m)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    m
}

/// The value of the module-scope `const NAME: u32` of `m`.
pub(super) fn const_u32(m: &naga::Module, name: &str) -> u32 {
    let init = m
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .map(|(_, c)| &m.global_expressions[c.init])
        .unwrap_or_else(|| panic!("no const {name}"));
    match init {
        naga::Expression::Literal(naga::Literal::U32(v)) => *v,
        other => panic!("const {name} is {other:?}, not a u32 literal"),
    }
}

/// (size, [(member, offset)]) of the WGSL struct `name` of `m`, as naga's front end laid it
/// out (bytes).
fn struct_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    for (_, t) in m.types.iter() {
        if t.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &t.inner {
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

/// Assert that the WGSL struct `name` of `m` is `size` bytes long and that its members are
/// exactly the named ones (padding, named `_…` or `pad…`, aside), each at the given offset (bytes): the
/// host mirror's `size_of` and `offset_of!`. A member left out of `members` fails, so a
/// reordering of any two fields is caught.
pub(super) fn assert_layout(m: &naga::Module, name: &str, size: usize, members: &[(&str, usize)]) {
    let (span, offsets) = struct_layout(m, name);
    assert_eq!(span as usize, size, "{name}: size");
    let wgsl: Vec<&str> = offsets
        .iter()
        .map(|o| o.0.as_str())
        .filter(|n| !n.starts_with('_') && !n.starts_with("pad"))
        .collect();
    let mut given: Vec<&str> = members.iter().map(|m| m.0).collect();
    let mut all = wgsl.clone();
    given.sort_unstable();
    all.sort_unstable();
    assert_eq!(
        given, all,
        "{name}: the members checked must be every member of {wgsl:?}"
    );
    for (member, offset) in members {
        let found = offsets
            .iter()
            .find(|o| o.0 == *member)
            .unwrap_or_else(|| panic!("{name}.{member}: no such member"));
        assert_eq!(found.1 as usize, *offset, "{name}.{member}");
    }
}

/// `layout_agrees!(module, "Wgsl", Host { a, b })`: the WGSL struct `Wgsl` of `module` has
/// the size of the host type `Host`, and its members `a`, `b` (named as the host's fields) sit
/// at the host fields' offsets.
macro_rules! layout_agrees {
    ($m:expr, $wgsl:literal, $host:ty { $($field:ident),* $(,)? }) => {
        $crate::backend::gpu::wgsl::assert_layout(
            $m,
            $wgsl,
            std::mem::size_of::<$host>(),
            &[$((stringify!($field), std::mem::offset_of!($host, $field))),*],
        )
    };
}
pub(super) use layout_agrees;
