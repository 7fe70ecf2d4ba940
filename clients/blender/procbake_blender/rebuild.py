"""A shader node tree that rebuilds a procbake refinement at render time from the original
texture and the bake's LUT tiles, the way pov/verify.pov does in POV-Ray (SPEC §5, §8):

  C(P) = Σ_i ŵ_i(P)·[Tex(U_i)·(1 − c_i·f2(P)) + F_{m_i}(P)·c_i·f2(P)]        (eq. 5)

with the corners U_i of the texel lattice read without interpolation at their centres,
ŵ_i the bilinear weights or the fractal weights of eq. 2 (R from luts/lut_r, the corner
offsets o(U_i) = k/256 from luts/offsets.png), f and f2 from luts/lut_f_*, luts/lut_f2
(bilinear with wrap: Cycles' Linear + Repeat, texel centres at +0.5 as the tiles' layout
pins), and the per-texel material from pov/materials.png (code 0: texture kept; k + 1: the
k-th material in use). Every number comes from report.json (the job as understood, the plan).

Coordinates: UV (0, 0) is the bottom-left of the image; texture point u = x·W,
v = (1 − y)·H (the engine's rows grow downwards). With "Snap" = 1 the tree evaluates at the
centre of the bake pixel containing the UV, as the bake sampled it (for exact comparison);
with 0 it is continuous (any render resolution).

Only this module builds nodes; it needs bpy but no network."""
import math

import bpy

GROUP_PREFIX = "procbake rebuild"


# --- engine numbers reproduced in Python ---------------------------------------------------
# pattern_offset() of engine/src/refine.cpp (hash64 = splitmix64 finaliser, hash_combine):
# where material m's (and f2's, m = −1) tile is sampled. Checked by the add-on test, which
# renders the tree and compares it with the bake.
_M64 = (1 << 64) - 1


def _hash64(x):
    x = (x + 0x9E3779B97F4A7C15) & _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


def _hash_combine(h, v):
    return _hash64((h ^ ((v + 0x632BE59BD9B4E019 + (h << 6) + (h >> 2)) & _M64)) & _M64)


def pattern_offset(seed, material):
    h = _hash_combine(_hash64((seed ^ 0x0FF5E7A11) & _M64), (material + 1) & _M64)
    return ((h & 65535) / 256.0 + 1.0 / 512.0, ((h >> 16) & 65535) / 256.0 + 1.0 / 512.0)


def srgb_hex_to_linear(hexstr):
    out = []
    for i in (1, 3, 5):
        c = int(hexstr[i:i + 2], 16) / 255.0
        out.append(c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4)
    return out


# --- a small node-building helper -----------------------------------------------------------

class Builder:
    def __init__(self, tree):
        self.tree = tree
        self.nodes = tree.nodes
        self.links = tree.links
        self.x = 0
        self.count = 0

    def node(self, kind, **props):
        n = self.nodes.new(kind)
        for k, v in props.items():
            setattr(n, k, v)
        self.count += 1
        n.location = (200 * (self.count // 40), -120 * (self.count % 40))
        return n

    def _feed(self, sock, v):
        if isinstance(v, (int, float)):
            sock.default_value = float(v)
        elif isinstance(v, (list, tuple)):
            sock.default_value = tuple(v) if len(sock.default_value) == len(v) else tuple(v) + (1.0,)
        else:
            self.links.new(v, sock)

    def math(self, op, a, b=None, c=None):
        n = self.node("ShaderNodeMath", operation=op)
        n.use_clamp = False
        self._feed(n.inputs[0], a)
        if b is not None:
            self._feed(n.inputs[1], b)
        if c is not None:
            self._feed(n.inputs[2], c)
        return n.outputs[0]

    def add(self, a, b):
        return self.math("ADD", a, b)

    def sub(self, a, b):
        return self.math("SUBTRACT", a, b)

    def mul(self, a, b):
        return self.math("MULTIPLY", a, b)

    def div(self, a, b):
        return self.math("DIVIDE", a, b)

    def floor(self, a):
        return self.math("FLOOR", a)

    def vmath(self, op, a, b=None, scale=None):
        n = self.node("ShaderNodeVectorMath", operation=op)
        self._feed(n.inputs[0], a)
        if b is not None:
            self._feed(n.inputs[1], b)
        if scale is not None:
            self._feed(n.inputs[3], scale)
        return n.outputs[0]

    def vec(self, x, y):
        n = self.node("ShaderNodeCombineXYZ")
        self._feed(n.inputs[0], x)
        self._feed(n.inputs[1], y)
        n.inputs[2].default_value = 0.0
        return n.outputs[0]

    def sep(self, v):
        n = self.node("ShaderNodeSeparateXYZ")
        self._feed(n.inputs[0], v)
        return n.outputs

    def image(self, img, vector, interpolation, extension):
        n = self.node("ShaderNodeTexImage", interpolation=interpolation, extension=extension)
        n.image = img
        self._feed(n.inputs[0], vector)
        return n.outputs["Color"]

    def scalar_of(self, color):
        return self.sep(color)[0]


def _wrap(b, i, n, mode):
    """engine wrap_index() for integer-valued float i in a grid of n."""
    if n <= 1:
        return 0.0
    if mode == "clamp":
        return b.math("MINIMUM", b.math("MAXIMUM", i, 0.0), n - 1)
    if mode == "repeat":
        return b.sub(i, b.mul(n, b.floor(b.div(i, n))))
    r = b.sub(i, b.mul(2 * n, b.floor(b.div(i, 2 * n))))  # mirror
    lt = b.math("LESS_THAN", r, n)  # 1 when r < n
    return b.add(b.mul(lt, r), b.mul(b.sub(1.0, lt), b.sub(2 * n - 1, r)))


def build_rebuild_group(report, images, name=None):
    """Builds (or replaces) the node group from report.json and the loaded images:
    images = {"texture", "offsets", "materials", "lut_r", "lut_f2", "lut_f_<m>"} (bpy images,
    those the plan needs). The group has inputs UV (vector) and Snap (0/1) and outputs Color.
    Returns the group."""
    gen = build_rebuild_group_steps(report, images, name)
    try:
        while True:
            next(gen)
    except StopIteration as e:
        return e.value


def _period(report):
    """The functions' period (P_x, P_y) in texels (SPEC §5): the plan's resolved
    `period.texels`, else the job's top-level `period` (a number or [Px, Py])."""
    p = (report.get("plan", {}).get("period") or {}).get("texels")
    if p is None:
        p = report["job"].get("period")
    if isinstance(p, (int, float)):
        p = [p, p]
    if not isinstance(p, (list, tuple)) or len(p) != 2:
        raise ValueError("report.json names no period: the rebuild needs the LUT tiles' period")
    return float(p[0]), float(p[1])


def _corners(b, interp, u, v, W, H, wrap):
    """The corners [(x, y, bilinear weight)] of texture point (u, v): one for nearest,
    four for the others (eq. 1 with the SPEC's erratum); x, y wrapped texel indices."""
    if interp == "nearest":
        return [(_wrap(b, b.floor(u), W, wrap), _wrap(b, b.floor(v), H, wrap), 1.0)]
    su, sv = b.sub(u, 0.5), b.sub(v, 0.5)
    i0, j0 = b.floor(su), b.floor(sv)
    tx, ty = b.sub(su, i0), b.sub(sv, j0)
    ox, oy = b.sub(1.0, tx), b.sub(1.0, ty)
    x0, x1 = _wrap(b, i0, W, wrap), _wrap(b, b.add(i0, 1.0), W, wrap)
    y0, y1 = _wrap(b, j0, H, wrap), _wrap(b, b.add(j0, 1.0), H, wrap)
    return [(x0, y0, b.mul(ox, oy)), (x1, y0, b.mul(tx, oy)), (x0, y1, b.mul(ox, ty)), (x1, y1, b.mul(tx, ty))]


def _fractal_weights(b, ip, images, corners, texel_uv, u, v, Lx, Ly):
    """Generator (yields once per corner) returning the fractal weights (eq. 2):
    r = r_min + (1 − r_min)·(1 − a + a·R(P·s_r + o(U))), normalised over the four corners;
    the bilinear weights unchanged when the amplitude a is 0. `ip`: the job's interpolation."""
    r_min, a, s_r = float(ip["r_min"]), float(ip.get("amplitude", 1.0)), float(ip["scale"])
    if a == 0.0:
        return [c[2] for c in corners]
    wr = []
    for (cx, cy, w) in corners:
        off = b.sep(b.image(images["offsets"], texel_uv(cx, cy), "Closest", "EXTEND"))
        kx = b.floor(b.add(b.mul(off[0], 65535.0 / 4.0), 0.5))
        ky = b.floor(b.add(b.mul(off[1], 65535.0 / 4.0), 0.5))
        # R's tile covers its own period in q = P·s_r + o: (P_x·s_r, P_y·s_r).
        LRx, LRy = Lx * s_r, Ly * s_r
        qx = b.add(b.mul(u, s_r), b.math("MODULO", b.div(kx, 256.0), LRx))
        qy = b.add(b.mul(v, s_r), b.math("MODULO", b.div(ky, 256.0), LRy))
        R = b.scalar_of(b.image(images["lut_r"], b.vec(b.div(qx, LRx), b.sub(1.0, b.div(qy, LRy))),
                                "Linear", "REPEAT"))
        r = b.add(r_min, b.mul(1.0 - r_min, b.add(1.0 - a, b.mul(a, R))))
        wr.append(b.mul(w, r))
        yield
    total = b.add(b.add(wr[0], wr[1]), b.add(wr[2], wr[3]))
    return [b.div(x, total) for x in wr]


def _material_terms(b, job, images, used, seed, blend, tile):
    """Generator (yields once per material) returning the per-material terms shared by the
    corners, T = t + c·f2·(F(p, t) − t): [(code, "explicit", c·f2, F) or
    (code, "tinted", gain, None)] for the evaluated materials `used`; `tile(img, offset)`
    samples a LUT tile at the texture point."""
    f2 = 1.0
    if blend == "nonuniform" and used:
        f2 = tile(images["lut_f2"], pattern_offset(seed, -1))
    mats = []
    for k, m in enumerate(used):
        yield
        spec = job["materials"][m]
        p = tile(images["lut_f_%d" % m], pattern_offset(seed, m))
        c = float(spec["coef"])
        cf2 = b.mul(c, f2) if not isinstance(f2, float) else c
        ramp = spec.get("ramp", {})
        if "colors" in ramp:
            c0, c1 = srgb_hex_to_linear(ramp["colors"][0]), srgb_hex_to_linear(ramp["colors"][1])
            span = [c1[i] - c0[i] for i in range(3)]
            F = b.vmath("ADD", b.vmath("SCALE", span, scale=p), c0)
            mats.append((k + 1, "explicit", cf2, F))
        else:
            lo, hi = float(ramp.get("lo", 0.4)), float(ramp.get("hi", 1.6))
            gain = b.mul(cf2, b.add(lo - 1.0, b.mul(hi - lo, p)))  # T = t·(1 + gain)
            mats.append((k + 1, "tinted", gain, None))
    return mats


def build_rebuild_group_steps(report, images, name=None):
    """Generator form of build_rebuild_group: yields between groups of nodes so that a
    timer can spread the work over several UI ticks; its return value is the group."""
    job, plan = report["job"], report["plan"]
    W, H = plan["texture"]["width"], plan["texture"]["height"]
    OW, OH = plan["output"]["width"], plan["output"]["height"]
    interp = plan["interpolation"]
    wrap = plan["wrap"]
    blend = plan["blend"]
    Lx, Ly = _period(report)
    seed = int(job.get("seed", 0))
    used = [m["index"] for m in plan["materials"] if m["evaluated"]]
    name = name or "%s %s" % (GROUP_PREFIX, report.get("id", "bake"))
    old = bpy.data.node_groups.get(name)
    if old:
        bpy.data.node_groups.remove(old)
    g = bpy.data.node_groups.new(name, "ShaderNodeTree")
    g.inputs.new("NodeSocketVector", "UV")
    g.inputs.new("NodeSocketFloat", "Snap")
    g.outputs.new("NodeSocketColor", "Color")
    b = Builder(g)
    gin = b.node("NodeGroupInput")
    gout = b.node("NodeGroupOutput")
    uvx, uvy, _ = b.sep(gin.outputs["UV"])
    snap = gin.outputs["Snap"]

    # Texture point (u, v); snapped: the bake pixel's centre, u = (x + 0.5)·W/W'.
    uc = b.mul(uvx, W)
    vc = b.mul(b.sub(1.0, uvy), H)
    us = b.mul(b.add(b.floor(b.mul(uvx, OW)), 0.5), W / OW)
    vs = b.mul(b.add(b.floor(b.mul(b.sub(1.0, uvy), OH)), 0.5), H / OH)
    u = b.add(uc, b.mul(snap, b.sub(us, uc)))
    v = b.add(vc, b.mul(snap, b.sub(vs, vc)))

    yield

    def texel_uv(i, j):
        return b.vec(b.div(b.add(i, 0.5), W), b.sub(1.0, b.div(b.add(j, 0.5), H)))

    corners = _corners(b, interp, u, v, W, H, wrap)
    weights = [c[2] for c in corners]
    if interp == "fractal" and plan.get("r"):
        weights = yield from _fractal_weights(b, job["interpolation"], images, corners, texel_uv, u, v, Lx, Ly)

    def tile(img, ofs):
        # Offsets are reduced modulo the period in double here, so the float sums stay small.
        ox, oy = math.fmod(ofs[0], Lx), math.fmod(ofs[1], Ly)
        vec = b.vec(b.div(b.add(u, ox), Lx), b.sub(1.0, b.div(b.add(v, oy), Ly)))
        return b.scalar_of(b.image(img, vec, "Linear", "REPEAT"))

    mats = yield from _material_terms(b, job, images, used, seed, blend, tile)

    acc = None
    for (cx, cy, _), w in zip(corners, weights):
        yield
        uvt = texel_uv(cx, cy)
        t = b.image(images["texture"], uvt, "Closest", "EXTEND")
        T = t
        if mats:
            code = b.floor(b.add(b.mul(b.scalar_of(b.image(images["materials"], uvt, "Closest", "EXTEND")), 65535.0), 0.5)) \
                if "materials" in images else 1.0
            for (cval, kind, x, F) in mats:
                yield
                sel = b.math("COMPARE", code, float(cval), 0.25) if not isinstance(code, float) else float(code == cval)
                if kind == "tinted":
                    T = b.vmath("ADD", T, b.vmath("SCALE", t, scale=b.mul(sel, x) if not isinstance(sel, float) else x))
                else:
                    d = b.vmath("SUBTRACT", F, t)
                    s = b.mul(sel, x) if not isinstance(sel, float) else x
                    T = b.vmath("ADD", T, b.vmath("SCALE", d, scale=s))
        term = b.vmath("SCALE", T, scale=w)
        acc = term if acc is None else b.vmath("ADD", acc, term)
    yield
    b.links.new(acc, gout.inputs["Color"])
    g["procbake_nodes"] = b.count
    return g


def build_material(report, images, material_name, snap=0.0):
    """A material whose surface is Emission(rebuilt colour): the rebuild group fed by UV."""
    mat = bpy.data.materials.get(material_name) or bpy.data.materials.new(material_name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    group = build_rebuild_group(report, images)
    coord = nt.nodes.new("ShaderNodeTexCoord")
    gnode = nt.nodes.new("ShaderNodeGroup")
    gnode.node_tree = group
    gnode.inputs["Snap"].default_value = snap
    emit = nt.nodes.new("ShaderNodeEmission")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(coord.outputs["UV"], gnode.inputs["UV"])
    nt.links.new(gnode.outputs["Color"], emit.inputs["Color"])
    nt.links.new(emit.outputs["Emission"], out.inputs["Surface"])
    coord.location, gnode.location, emit.location, out.location = (-600, 0), (-350, 0), (-100, 0), (150, 0)
    return mat
