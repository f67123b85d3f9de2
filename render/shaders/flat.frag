#version 330 core
// The study's unlit fragment shader (pyrender's RenderFlags.FLAT path): base colour factor x
// base-colour texture (sampled from an sRGB texture, so in linear light) x the vertex colour
// (lit on the CPU, linear light). The vertex colour's alpha carries the glTF alpha mode:
// a >= 0: multiply (OPAQUE is drawn without blending, BLEND with it); a < 0: MASK with cutoff -a
// (texels below it are discarded, the rest drawn opaque).
// display_blend (BLEND parts, drawn with the framebuffer's sRGB conversion off): the colour is
// written sRGB-encoded, so it is blended over the display values, as glTF viewers blend (a
// lens or hair card authored that way looks the same here, not fogged by a linear-light blend).
// HAS_NORMAL_TEX (a glTF normalTexture): the part is lit here, per pixel, by the same rig as the
// CPU's per-vertex lighting (render/lighting.py), with the normal from the tangent-space map
// (tbn from pyrender's flat.vert); its vertex colour then carries the unlit albedo.

struct Material {
    vec3 emissive_factor;
    vec4 base_color_factor;
    float metallic_factor;
    float roughness_factor;
#ifdef HAS_BASE_COLOR_TEX
    sampler2D base_color_texture;
#endif
#ifdef HAS_NORMAL_TEX
    sampler2D normal_texture;
#endif
};

uniform Material material;
uniform bool display_blend;

#ifdef TEXCOORD_0_LOC
in vec2 uv_0;
#endif
#ifdef COLOR_0_LOC
in vec4 color_multiplier;
#endif

#ifdef HAS_NORMAL_TEX
in mat3 tbn;
uniform vec3 light_key_dir;
uniform vec3 light_fill_dir;
uniform vec3 light_rim_dir;
uniform vec3 light_key;
uniform vec3 light_fill;
uniform float light_rim;
uniform float light_ambient;
uniform float normal_scale;

vec3 irradiance(vec3 n)
{
    vec3 e = vec3(light_ambient * (0.75 + 0.25 * n.y));
    e += light_key * max(dot(n, light_key_dir), 0.0);
    e += light_fill * max(dot(n, light_fill_dir), 0.0);
    float r = max(dot(n, light_rim_dir), 0.0);
    return e + vec3(light_rim * r * r);
}
#endif

out vec4 frag_color;

void main()
{
    vec4 c = material.base_color_factor;
#ifdef HAS_BASE_COLOR_TEX
    c = c * texture(material.base_color_texture, uv_0);
#endif
#ifdef COLOR_0_LOC
#ifdef HAS_NORMAL_TEX
    vec3 tn = texture(material.normal_texture, uv_0).rgb * 2.0 - 1.0;
    tn.xy *= normal_scale;
    c.rgb *= min(color_multiplier.rgb * irradiance(normalize(tbn * tn)), vec3(1.0));
#else
    c.rgb *= color_multiplier.rgb;
#endif
    if (color_multiplier.a < 0.0) {
        if (c.a < -color_multiplier.a) discard;
        c.a = 1.0;
    } else {
        c.a *= color_multiplier.a;
    }
#endif
    frag_color = clamp(c, 0.0, 1.0);
    if (display_blend) {
        vec3 x = frag_color.rgb;
        frag_color.rgb = mix(12.92 * x, 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, x));
    }
}
