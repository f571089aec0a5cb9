"""GLSL 4.30 sources of the client's passes (float32 throughout, as a GPU computes).

Seeded bugs are compiled in with ``#define BUG_<NAME>`` lines (see :data:`hybridocc_gl.BUGS`).
glClipControl(GL_UPPER_LEFT, GL_ZERO_TO_ONE): NDC depth in [0, 1] as in the spec.  The
rasterization passes negate NDC y (the fill rule, see pipeline.py), so their images are
bottom-up in memory: flipped on readback, and the lookup flips the map's rows.  The
full-screen passes read textures uploaded from [row, col] arrays, whose memory row 0 is the
spec's row 0, and write the same way: for them gl_FragCoord.y is the spec's row + 0.5.
"""

GBUFFER_VS = """
uniform mat4 view_projection;
uniform float mirror;           // -1 mirrors both axes (seeded bug: the other fill rule)
in vec3 in_position;
in vec3 in_normal;
in vec3 in_albedo;
out vec3 v_normal;
out vec3 v_albedo;
void main() {
    vec4 clip = view_projection * vec4(in_position, 1.0);
    clip.xy *= vec2(mirror, -mirror);   // upside down: see pipeline.py (fill rule)
    gl_Position = clip;
    v_normal = in_normal;
    v_albedo = in_albedo;
}
"""

GBUFFER_FS = """
in vec3 v_normal;
in vec3 v_albedo;
layout(location = 0) out float out_depth;
layout(location = 1) out vec4 out_normal;
layout(location = 2) out vec4 out_albedo;
layout(location = 3) out int out_id;
void main() {
    out_depth = gl_FragCoord.z;
    float l = length(v_normal);
    out_normal = vec4(l > 0.0 ? v_normal / l : vec3(0.0), 0.0);
    out_albedo = vec4(v_albedo, 0.0);
    out_id = gl_PrimitiveID;        // triangles are drawn in index order in one draw call
}
"""

SHADOW_VS = """
uniform vec4 rows[3];           // the light's 3 x 4 map matrix: world -> (x_texel, y_texel, depth)
uniform float resolution;
uniform float mirror;
in vec3 in_position;
void main() {
    vec4 p = vec4(in_position, 1.0);
    float x = dot(rows[0], p), y = dot(rows[1], p), z = dot(rows[2], p);
    // the map's NDC (hybridocc's shadow_projection), y negated as for the G-buffer: x_texel = (x_ndc + 1) R / 2, y_texel = (1 - y_ndc) R / 2
    gl_Position = vec4(mirror * (2.0 * x / resolution - 1.0), -mirror * (1.0 - 2.0 * y / resolution), z, 1.0);
}
"""

SHADOW_FS = """
void main() {}
"""

def _pixel(bug):
    """The pixel a full-screen pass works on: gl_FragCoord.xy is the pixel centre (col + 0.5,
    row + 0.5).  Seeded bug ``BUG_<bug>``: taken as the corner, ``+ 0.5`` moves every read one
    pixel diagonally (the pass computes pixel (col + 1, row + 1) into pixel (col, row))."""
    return f"""
#ifdef BUG_{bug}
    ivec2 pix = ivec2(gl_FragCoord.xy + 0.5);
#else
    ivec2 pix = ivec2(gl_FragCoord.xy);
#endif
"""


FULLSCREEN_VS = """
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

# shared by the global pass and SSAO: docs/spec.md, "Global pass" step 1; docs/ssao.md, section 5
RECONSTRUCT = """
uniform float near;
uniform float far;
uniform float p00;
uniform float p11;
uniform vec2 size;
float linear_depth(float z) {
    return z == 1.0 ? far : near * far / (far - z * (far - near));
}
vec3 view_position(ivec2 pix, float z) {
#ifdef BUG_NO_HALF_PIXEL
    vec2 centre = vec2(pix);
#else
    vec2 centre = vec2(pix) + 0.5;
#endif
    float d = linear_depth(z);
    float xn = 2.0 * centre.x / size.x - 1.0;
    float yn = 1.0 - 2.0 * centre.y / size.y;
    return vec3(xn * d / p00, yn * d / p11, -d);
}
"""

GLOBAL_FS = RECONSTRUCT + """
struct Light {
    vec4 direction;             // xyz towards the light
    vec4 irradiance;            // rgb, luminance weight
    vec4 rows[3];               // map matrix
    vec4 frame;                 // texel_size, depth_range, noise shift row, noise shift col
};
layout(std430, binding = 0) readonly buffer Lights { Light lights[]; };
uniform int first;
uniform int count;
uniform sampler2D depth_tex;
uniform sampler2D normal_tex;
uniform isampler2D id_tex;
uniform sampler2D noise_tex;
#ifdef BUG_SHADOW_HARDWARE_PCF
uniform sampler2DArrayShadow maps;     // GL_LINEAR + GL_COMPARE_REF_TO_TEXTURE: 2 x 2 bilinear PCF
#else
uniform sampler2DArray maps;
#endif
uniform mat4 view_to_world;
uniform mat3 world_to_view;
uniform vec3 eye;
uniform float noise_radius;
uniform float bias_texels;
uniform int map_size;
uniform int noise_size;
uniform int flip_x;
uniform int flip_y;
layout(location = 0) out vec4 out_rgbw;     // sum E c v (rgb), sum Y c
layout(location = 1) out vec4 out_visible;  // sum Y c v
void main() {""" + _pixel("GLOBAL_FRAGCOORD_CORNER") + """    out_rgbw = vec4(0.0);
    out_visible = vec4(0.0);
    if (texelFetch(id_tex, pix, 0).r < 0) return;
    vec3 p = (view_to_world * vec4(view_position(pix, texelFetch(depth_tex, pix, 0).r), 1.0)).xyz;
    vec3 n = texelFetch(normal_tex, pix, 0).xyz;
#ifndef BUG_NO_FACE_CAMERA
    if (dot(n, eye - p) < 0.0) n = -n;
#endif
    vec4 hp = vec4(p, 1.0);
#ifdef BUG_LIGHTS_SKIP_LAST_OF_BATCH
    int batch_lights = count - 1;
#else
    int batch_lights = count;
#endif
    for (int b = 0; b < batch_lights; ++b) {
        Light L = lights[first + b];
        float c = dot(n, L.direction.xyz);
        if (!(c > 0.0)) continue;
        vec3 s = vec3(dot(L.rows[0], hp), dot(L.rows[1], hp), dot(L.rows[2], hp));
        ivec2 shift = ivec2(L.frame.w, L.frame.z);   // (col, row)
#ifdef BUG_NOISE_NOT_TILED_PER_LIGHT
        shift = ivec2(0);
#endif
        ivec2 cell = (pix + shift) % noise_size;
#ifdef BUG_NOISE_TRANSPOSED
        cell = cell.yx;
#endif
        vec2 offset = noise_radius * texelFetch(noise_tex, cell, 0).xy;
#ifdef BUG_NO_NOISE_OFFSET
        offset = vec2(0.0);
#endif
#ifdef BUG_SHADOW_LOOKUP_HALF_TEXEL
        ivec2 t = ivec2(floor(s.xy + offset + 0.5));   // texel centres taken at integers
#else
        ivec2 t = ivec2(floor(s.xy + offset));
#endif
        float visible = 1.0;
        if (all(greaterThanEqual(t, ivec2(0))) && all(lessThan(t, ivec2(map_size)))) {
            float cb = c;
#ifdef BUG_BIAS_WRONG_NORMAL
            cb = dot(world_to_view * n, L.direction.xyz);   // view-space normal, world-space light
#endif
            cb = min(cb, 1.0);   // a cosine above 1 by rounding would make the tangent NaN
            float tan_l = sqrt(1.0 - cb * cb) / cb;
            float bias = L.frame.x * (bias_texels + (0.70710678118654752 + noise_radius) * tan_l) / L.frame.y;
#ifdef BUG_BIAS_HALVED
            bias *= 0.5;
#endif
#ifdef BUG_SHADOW_HARDWARE_PCF
            vec2 uv = (s.xy + offset) / float(map_size);   // texel t spans [t, t + 1) / R
            uv = vec2(flip_x != 0 ? 1.0 - uv.x : uv.x, flip_y != 0 ? 1.0 - uv.y : uv.y);
            visible = texture(maps, vec4(uv, float(b), s.z - bias));
#else
            ivec2 tt = ivec2(flip_x != 0 ? map_size - 1 - t.x : t.x, flip_y != 0 ? map_size - 1 - t.y : t.y);
            float stored = texelFetch(maps, ivec3(tt, b), 0).r;
#ifdef BUG_SHADOW_FLOAT16
            stored = unpackHalf2x16(packHalf2x16(vec2(stored, 0.0))).x;
#endif
            if (s.z - bias > stored) visible = 0.0;
#endif
        }
        float y = L.irradiance.w * c;
        out_rgbw += vec4(L.irradiance.rgb * (c * visible), y);
        out_visible.x += y * visible;
    }
}
"""

RESOLVE_FS = RECONSTRUCT + """
uniform sampler2D rgbw_tex;
uniform sampler2D visible_tex;
uniform sampler2D albedo_tex;
uniform sampler2D depth_tex;
uniform isampler2D id_tex;
uniform mat4 view_to_world;
layout(location = 0) out vec4 out_global;
layout(location = 1) out float out_visibility;
layout(location = 2) out vec4 out_position;
void main() {
    ivec2 pix = ivec2(gl_FragCoord.xy);
    out_position = view_to_world * vec4(view_position(pix, texelFetch(depth_tex, pix, 0).r), 1.0);
    if (texelFetch(id_tex, pix, 0).r < 0) { out_global = vec4(0.0); out_visibility = 1.0; return; }
    vec4 acc = texelFetch(rgbw_tex, pix, 0);
    vec3 albedo = texelFetch(albedo_tex, pix, 0).rgb;
#ifdef BUG_NO_DIVIDE_BY_PI
    out_global = vec4(albedo * acc.rgb, 0.0);
#else
    out_global = vec4(albedo / 3.14159265358979324 * acc.rgb, 0.0);
#endif
    out_visibility = acc.w > 0.0 ? texelFetch(visible_tex, pix, 0).x / acc.w : 1.0;
}
"""

SSAO_FS = RECONSTRUCT + """
layout(std430, binding = 1) readonly buffer Kernel { vec4 kernel[]; };
layout(std430, binding = 2) readonly buffer Rotations { vec4 rotation_rows[]; };   // T*T cells x 3 rows
uniform sampler2D depth_tex;
uniform int samples;
uniform int tile;
uniform float radius;
uniform float bias;
layout(location = 0) out float out_ao;
void main() {""" + _pixel("SSAO_FRAGCOORD_CORNER") + """    float z = texelFetch(depth_tex, pix, 0).r;
    if (z == 1.0) { out_ao = 1.0; return; }
    vec3 P = view_position(pix, z);
    int cell = ((pix.y % tile) * tile + pix.x % tile) * 3;
    vec3 r0 = rotation_rows[cell].xyz, r1 = rotation_rows[cell + 1].xyz, r2 = rotation_rows[cell + 2].xyz;
    int hits = 0;
#ifdef BUG_SSAO_ONE_SAMPLE_SHORT
    int loop_samples = samples - 1;     // still divided by samples below
#else
    int loop_samples = samples;
#endif
    for (int i = 0; i < loop_samples; ++i) {
        vec3 k = kernel[i].xyz;
        vec3 S = P + radius * vec3(dot(r0, k), dot(r1, k), dot(r2, k));
        float ds = -S.z;
        if (!(ds >= near)) continue;
        float xw = (p00 * S.x / ds + 1.0) * 0.5 * size.x;
        float yw = (1.0 - p11 * S.y / ds) * 0.5 * size.y;
        if (!(xw >= 0.0 && xw < size.x && yw >= 0.0 && yw < size.y)) continue;
#ifdef BUG_SSAO_SAMPLE_UV_HALF_TEXEL
        float zq = texture(depth_tex, (vec2(xw, yw) + 0.5) / size).r;   // "texel centre": nearest rounds
#else
        float zq = texelFetch(depth_tex, ivec2(floor(vec2(xw, yw))), 0).r;
#endif
        if (zq == 1.0) continue;
        float diff = ds - linear_depth(zq);
        if (bias < diff && diff < radius) hits += 1;
    }
    float ao = 2.0 * float(samples - hits) / float(samples);
#ifdef BUG_AO_NOT_CLAMPED
    out_ao = ao;
#else
    out_ao = min(ao, 1.0);
#endif
}
"""

FILTER_FS = RECONSTRUCT + """
uniform sampler2D depth_tex;
uniform sampler2D ao_tex;
uniform float taps[17];
uniform int half_width;
uniform float tolerance;
layout(location = 0) out float out_ao;
void main() {""" + _pixel("FILTER_FRAGCOORD_CORNER") + """    ivec2 dims = ivec2(size);
    float z = texelFetch(depth_tex, pix, 0).r;
    if (z == 1.0) { out_ao = 1.0; return; }
    float dp = linear_depth(z);
    float acc = 0.0, wsum = 0.0;
#ifdef BUG_FILTER_ONE_TAP_SHORT
    int last = half_width - 1;          // one tap fewer in x and in y
#else
    int last = half_width;
#endif
    for (int dy = -half_width; dy <= last; ++dy) {
        for (int dx = -half_width; dx <= last; ++dx) {
            ivec2 q = pix + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, dims))) continue;
            float zq = texelFetch(depth_tex, q, 0).r;
            if (zq == 1.0) continue;
#ifndef BUG_FILTER_NO_DEPTH_CUT
            if (abs(linear_depth(zq) - dp) > tolerance * dp) continue;
#endif
            float w = taps[dy + half_width] * taps[dx + half_width];
            acc += w * texelFetch(ao_tex, q, 0).r;
            wsum += w;
        }
    }
    out_ao = acc / wsum;
}
"""

COMBINE_FS = """
uniform sampler2D global_tex;
uniform sampler2D ao_tex;
layout(location = 0) out vec4 out_final;
void main() {""" + _pixel("COMBINE_FRAGCOORD_CORNER") + """    vec3 g = texelFetch(global_tex, pix, 0).rgb;
    float ao = texelFetch(ao_tex, pix, 0).r;
#ifdef BUG_FINAL_GLOBAL_PLUS_AO
    out_final = vec4(g + ao, 0.0);
#else
    out_final = vec4(g * ao, 0.0);
#endif
}
"""
