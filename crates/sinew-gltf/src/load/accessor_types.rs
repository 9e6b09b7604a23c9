//! Which accessor component types each attribute semantic and animation path accepts.

use crate::accessor::ComponentType as Ct;

// Accessor type rules per attribute semantic: glTF 2.0 §3.7.2.1 "Overview" (the table of
// mesh attributes), widened by KHR_mesh_quantization for POSITION, NORMAL, TANGENT, TEXCOORD
// and morph target attributes.
pub(super) fn float(ct: Ct, _: bool) -> bool {
    ct == Ct::F32
}
/// POSITION and TEXCOORD_n: FLOAT, or any 8/16-bit integer, normalized or not
/// (KHR_mesh_quantization widens the core spec's types to these).
pub(super) fn float_or_small_int_ok(ct: Ct, _: bool) -> bool {
    ct == Ct::F32 || ct.is_small_int()
}
pub(super) fn signed_normalized_ok(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && matches!(ct, Ct::I8 | Ct::I16))
}
pub(super) fn unsigned_normalized_ok(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && matches!(ct, Ct::U8 | Ct::U16))
}
pub(super) fn joints_ok(ct: Ct, n: bool) -> bool {
    !n && matches!(ct, Ct::U8 | Ct::U16)
}
pub(super) fn indices_ok(ct: Ct, n: bool) -> bool {
    !n && matches!(ct, Ct::U8 | Ct::U16 | Ct::U32)
}

pub(super) fn signed_normalized_ok_any(ct: Ct, n: bool) -> bool {
    ct == Ct::F32 || (n && ct.is_small_int())
}
