#version 330 core
// The study's unlit fragment shader (pyrender's RenderFlags.FLAT path): base colour factor x
// base-colour texture (sampled from an sRGB texture, so in linear light) x the vertex colour
// (lit on the CPU, linear light). The vertex colour's alpha carries the glTF alpha mode:
// a >= 0: multiply (OPAQUE is drawn without blending, BLEND with it); a < 0: MASK with cutoff -a
// (texels below it are discarded, the rest drawn opaque).
// display_blend (BLEND parts, drawn with the framebuffer's sRGB conversion off): the colour is
// written sRGB-encoded, so it is blended over the display values, as glTF viewers blend (a
// lens or hair card authored that way looks the same here, not fogged by a linear-light blend).

struct Material {
    vec3 emissive_factor;
    vec4 base_color_factor;
    float metallic_factor;
    float roughness_factor;
#ifdef HAS_BASE_COLOR_TEX
    sampler2D base_color_texture;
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

out vec4 frag_color;

void main()
{
    vec4 c = material.base_color_factor;
#ifdef HAS_BASE_COLOR_TEX
    c = c * texture(material.base_color_texture, uv_0);
#endif
#ifdef COLOR_0_LOC
    c.rgb *= color_multiplier.rgb;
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
