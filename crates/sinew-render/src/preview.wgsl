// sinew-render's shader: world-space vertices (`vs`, uploaded from the CPU) or the GPU
// skinning system's output read in place (`vs_skinned`), base colour × COLOR_0 × texture,
// alpha cut-out, emissive, and a Lambert light plus a little light from the eye, both faces lit.
struct Globals { view_projection: mat4x4<f32>, eye: vec4<f32>, light: vec4<f32> };
@group(0) @binding(0) var<uniform> globals: Globals;

struct Material {
    base_color: vec4<f32>,
    emissive: vec4<f32>,
    // x: alpha cutoff (negative: none), y: 1 when unlit, z: 1 when opaque
    params: vec4<f32>,
};
@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var base_texture: texture_2d<f32>;
@group(1) @binding(2) var base_sampler: sampler;

// Where one GPU batch's skinned vertices are (sinew_skinning::gpu::OutputLayout, in 4-byte
// words): instance i, vertex v's position starts at word
// base + i · instance_stride + position_offset + v · position_stride; the same for normals
// (normal_stride 0: the batch has none).
struct Batch {
    base: u32,
    instance_stride: u32,
    position_offset: u32,
    position_stride: u32,
    normal_offset: u32,
    normal_stride: u32,
    _pad0: u32,
    _pad1: u32,
};
// Per instance of the batch: the mesh node's global matrix and its normal matrix (the inverse
// transpose of the upper 3×3, in a mat4 for alignment).
struct Instance { model: mat4x4<f32>, normal: mat4x4<f32> };
@group(2) @binding(0) var<uniform> batch: Batch;
@group(2) @binding(1) var<storage, read> instances: array<Instance>;
@group(2) @binding(2) var<storage, read> skinned: array<f32>;

struct Varyings {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) uv: vec2<f32>,
};

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>,
      @location(2) color: vec4<f32>, @location(3) uv: vec2<f32>) -> Varyings {
    var out: Varyings;
    out.clip = globals.view_projection * vec4<f32>(position, 1.0);
    out.world = position;
    out.normal = normal;
    out.color = color;
    out.uv = uv;
    return out;
}

fn skinned_vec3(word: u32) -> vec3<f32> {
    return vec3<f32>(skinned[word], skinned[word + 1u], skinned[word + 2u]);
}

@vertex
fn vs_skinned(@builtin(vertex_index) v: u32, @builtin(instance_index) i: u32,
              @location(2) color: vec4<f32>, @location(3) uv: vec2<f32>) -> Varyings {
    let first = batch.base + i * batch.instance_stride;
    let local = skinned_vec3(first + batch.position_offset + v * batch.position_stride);
    let instance = instances[i];
    let world = (instance.model * vec4<f32>(local, 1.0)).xyz;
    var normal = vec3<f32>(0.0);
    if (batch.normal_stride > 0u) {
        let n = skinned_vec3(first + batch.normal_offset + v * batch.normal_stride);
        normal = (instance.normal * vec4<f32>(n, 0.0)).xyz;
        normal = select(vec3<f32>(0.0), normalize(normal), dot(normal, normal) > 1e-20);
    }
    var out: Varyings;
    out.clip = globals.view_projection * vec4<f32>(world, 1.0);
    out.world = world;
    out.normal = normal;
    out.color = color;
    out.uv = uv;
    return out;
}

@fragment
fn fs(v: Varyings) -> @location(0) vec4<f32> {
    // Sampled and differentiated first: both need uniform control flow.
    let texel = textureSample(base_texture, base_sampler, v.uv);
    let face = cross(dpdx(v.world), dpdy(v.world));
    let base = material.base_color * v.color * texel;
    if (material.params.x >= 0.0 && base.a < material.params.x) {
        discard;
    }
    let alpha = select(base.a, 1.0, material.params.z > 0.5);
    if (material.params.y > 0.5) {
        return vec4<f32>(base.rgb + material.emissive.rgb, alpha);
    }
    let to_eye = normalize(globals.eye.xyz - v.world);
    // The vertex normal, or the face's where there is none (points and lines: none at all).
    var n = select(face, v.normal, dot(v.normal, v.normal) > 1e-12);
    n = select(to_eye, normalize(n), dot(n, n) > 1e-20);
    // Both faces lit: the normal turned towards the eye.
    n = select(n, -n, dot(n, to_eye) < 0.0);
    let light = 0.15 + 0.6 * max(dot(n, globals.light.xyz), 0.0) + 0.25 * max(dot(n, to_eye), 0.0);
    return vec4<f32>(base.rgb * light + material.emissive.rgb, alpha);
}
