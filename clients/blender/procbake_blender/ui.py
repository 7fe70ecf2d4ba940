"""The Shader Editor panel, its settings and operators, and applying a finished bake:
loading the artifacts with the right colour spaces, swapping the image, building the
rebuild node tree."""
import json
import os
import tempfile

import bpy

from . import jobs, rebuild

FUNCTIONS = ["water", "sand", "grass", "rock", "earth", "marble", "wood", "snow", "fbm", "turbulence",
             "ridged_multifractal", "hetero_terrain", "worley_f1"]


def colorspace(kind):
    """The name of `kind` ("linear" or "data") in this Blender's OCIO config."""
    names = bpy.types.ColorManagedInputColorspaceSettings.bl_rna.properties["name"].enum_items.keys()
    wanted = {"linear": ["Linear", "Linear Rec.709", "scene_linear", "Linear BT.709"],
              "data": ["Non-Color", "Raw", "Generic Data"],
              "srgb": ["sRGB", "sRGB 2.1"]}[kind]
    for n in wanted:
        if n in names:
            return n
    raise RuntimeError("no %s colour space among %s" % (kind, list(names)))


def load_image(path, kind, name=None):
    """Loads (or reloads) an image with colour space `kind`; data images never convert."""
    img = bpy.data.images.load(path, check_existing=True)
    img.reload()
    img.colorspace_settings.name = colorspace(kind)
    if name:
        img.name = name
    return img


def load_artifacts(folder, tag):
    """Loads what the add-on uses from a downloaded job folder: {"report", "refined",
    "height", "normal", "offsets", "materials", "lut_*"} (those present)."""
    with open(os.path.join(folder, "report.json")) as f:
        report = json.load(f)
    out = {"report": report}
    p = lambda *n: os.path.join(folder, *n)  # noqa: E731
    if os.path.exists(p("refined.exr")):
        out["refined"] = load_image(p("refined.exr"), "linear", "%s refined" % tag)
    for k in ("height", "normal"):
        if os.path.exists(p(k + ".exr")):
            out[k] = load_image(p(k + ".exr"), "data", "%s %s" % (tag, k))
    if os.path.exists(p("luts", "offsets.png")):
        out["offsets"] = load_image(p("luts", "offsets.png"), "data", "%s offsets" % tag)
    if os.path.exists(p("pov", "materials.png")):
        out["materials"] = load_image(p("pov", "materials.png"), "data", "%s materials" % tag)
    if os.path.isdir(p("luts")):
        for f in sorted(os.listdir(p("luts"))):
            if f.startswith("lut_") and f.endswith(".exr"):
                stem = f[:-4]
                key = "lut_f_" + stem.split("_")[2] if stem.startswith("lut_f_") else stem
                out[key] = load_image(p("luts", f), "data", "%s %s" % (tag, stem))
    return out


def image_bytes(img):
    """PNG bytes of an image: its file when it is a PNG on disk, else a saved copy."""
    path = bpy.path.abspath(img.filepath) if img.filepath else ""
    if path and os.path.isfile(path) and path.lower().endswith(".png") and not img.is_dirty:
        with open(path, "rb") as f:
            return f.read()
    fd, tmp = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    try:
        img.save_render(tmp)
        with open(tmp, "rb") as f:
            return f.read()
    finally:
        os.remove(tmp)


def build_job(settings):
    """The job document from the panel settings (docs/job.md). Always with LUTs and the
    pov/ folder, so the node tree can rebuild the bake."""
    mats = []
    for m in settings.materials:
        entry = {"function": m.function, "coef": m.coef}
        if len(settings.materials) > 1:
            entry["match"] = "#%02x%02x%02x" % tuple(int(round(c * 255)) for c in _linear_to_srgb(m.match))
        mats.append(entry)
    job = {"texture": "texture.png", "colorspace": "srgb",
           "output": {"scale": settings.scale},
           "interpolation": {"mode": settings.interpolation, "r_min": settings.r_min, "H": settings.H,
                             "lacunarity": settings.lacunarity, "octaves": settings.octaves},
           "materials": mats,
           "blend": {"mode": settings.blend},
           "lut": {"size": int(settings.lut_size), "period": settings.lut_period},
           "outputs": ["refined", "luts", "pov"] + (["height", "normal"] if settings.maps else []),
           "seed": settings.seed}
    return job


def _linear_to_srgb(rgb):
    return [12.92 * c if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055 for c in rgb[:3]]


def active_image_node(context):
    obj = context.active_object
    mat = obj.active_material if obj else None
    if not mat or not mat.use_nodes:
        return mat, None
    n = mat.node_tree.nodes.active
    if n and n.type == "TEX_IMAGE" and n.image:
        return mat, n
    for n in mat.node_tree.nodes:
        if n.type == "TEX_IMAGE" and n.image:
            return mat, n
    return mat, None


def swap_image(node, refined):
    """Result (a): the node shows the refined bake (linear EXR)."""
    node["procbake_original"] = node.image.name
    node.image = refined


def insert_rebuild(mat, node, loaded, snap=0.0):
    """Result (b): a rebuild group fed by UV replaces the image node's Color output."""
    imgs = dict(loaded)
    imgs["texture"] = node.image
    node.interpolation = "Closest"
    group = rebuild.build_rebuild_group(loaded["report"], imgs,
                                        name="%s %s" % (rebuild.GROUP_PREFIX, node.image.name))
    nt = mat.node_tree
    coord = nt.nodes.new("ShaderNodeTexCoord")
    gnode = nt.nodes.new("ShaderNodeGroup")
    gnode.node_tree = group
    gnode.inputs["Snap"].default_value = snap
    gnode.location = (node.location.x, node.location.y - 300)
    coord.location = (node.location.x - 250, node.location.y - 300)
    nt.links.new(coord.outputs["UV"], gnode.inputs["UV"])
    for link in list(nt.links):
        if link.from_node == node and link.from_socket.name == "Color":
            nt.links.new(gnode.outputs["Color"], link.to_socket)
    return gnode


# --- properties and operators ---------------------------------------------------------------

class ProcbakeMaterial(bpy.types.PropertyGroup):
    function: bpy.props.EnumProperty(name="Function", items=[(f, f, "") for f in FUNCTIONS], default="water")
    coef: bpy.props.FloatProperty(name="Coef", default=0.5, min=0.0, max=1.0)
    match: bpy.props.FloatVectorProperty(name="Colour", subtype="COLOR", size=3, min=0.0, max=1.0,
                                         default=(0.03, 0.08, 0.35))


class ProcbakeSettings(bpy.types.PropertyGroup):
    materials: bpy.props.CollectionProperty(type=ProcbakeMaterial)
    interpolation: bpy.props.EnumProperty(name="Interpolation", default="fractal",
                                          items=[(k, k, "") for k in ("nearest", "bilinear", "fractal")])
    blend: bpy.props.EnumProperty(name="Blend", default="nonuniform", items=[(k, k, "") for k in ("uniform", "nonuniform")])
    scale: bpy.props.FloatProperty(name="Scale", default=4.0, min=0.25, max=64.0)
    r_min: bpy.props.FloatProperty(name="r_min", default=0.1, min=0.0, max=1.0)
    H: bpy.props.FloatProperty(name="H", default=1.0, min=0.0, max=3.0)
    lacunarity: bpy.props.FloatProperty(name="Lacunarity", default=2.0, min=1.01, max=16.0)
    octaves: bpy.props.FloatProperty(name="Octaves", default=3.0, min=0.0, max=12.0)
    lut_size: bpy.props.EnumProperty(name="LUT size", default="256",
                                     items=[(str(n), str(n), "") for n in (64, 128, 256, 512, 1024)])
    lut_period: bpy.props.FloatProperty(name="LUT period", default=4.0, min=1.0, max=64.0)
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0)
    maps: bpy.props.BoolProperty(name="Height and normal maps", default=True)
    result: bpy.props.EnumProperty(name="Result", default="REBUILD",
                                   items=[("SWAP", "Swap image", "Replace the image with the refined bake"),
                                          ("REBUILD", "Rebuild node tree", "Rebuild the refinement at render time")])
    status: bpy.props.StringProperty(name="Status", default="")
    progress: bpy.props.FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    folder: bpy.props.StringProperty(name="Folder", default="")


_current = {"job": None}


def _update(job):
    s = bpy.context.scene.procbake
    s.status = job.state + (": " + job.error if job.error else "") + (" (%s)" % job.job_id if job.job_id else "")
    s.progress = job.progress


class PROCBAKE_OT_submit(bpy.types.Operator):
    bl_idname = "procbake.submit"
    bl_label = "Bake with procbake"
    bl_description = "Submit the active image texture to the procbaked server (runs in the background)"

    def execute(self, context):
        from . import prefs
        mat, node = active_image_node(context)
        if node is None:
            self.report({"ERROR"}, "procbake: select an Image Texture node with an image")
            return {"CANCELLED"}
        s = context.scene.procbake
        if not s.materials:
            s.materials.add()
        p = prefs(context)
        job_doc = build_job(s)
        folder = jobs.job_folder(p.download_dir, "job-%s" % bpy.path.clean_name(node.image.name))
        mat_name, node_name, result = mat.name, node.name, s.result

        def done(job):
            # Main thread: the node may be gone; look it up again by name.
            m = bpy.data.materials.get(mat_name)
            n = m.node_tree.nodes.get(node_name) if m else None
            loaded = load_artifacts(job.folder, job.job_id)
            bpy.context.scene.procbake.folder = job.folder
            if n is None:
                return
            if result == "SWAP":
                swap_image(n, loaded["refined"])
            else:
                insert_rebuild(m, n, loaded)

        _current["job"] = jobs.submit(p.server_url, p.token, job_doc, {"texture": image_bytes(node.image)}, folder, done)
        s.status, s.progress = "submitting", 0.0
        return {"FINISHED"}


class PROCBAKE_OT_cancel(bpy.types.Operator):
    bl_idname = "procbake.cancel"
    bl_label = "Cancel"

    def execute(self, context):
        if _current["job"]:
            jobs.cancel(_current["job"])
        return {"FINISHED"}


class PROCBAKE_OT_material_add(bpy.types.Operator):
    bl_idname = "procbake.material_add"
    bl_label = "Add material"

    def execute(self, context):
        context.scene.procbake.materials.add()
        return {"FINISHED"}


class PROCBAKE_OT_material_remove(bpy.types.Operator):
    bl_idname = "procbake.material_remove"
    bl_label = "Remove material"
    index: bpy.props.IntProperty()

    def execute(self, context):
        context.scene.procbake.materials.remove(self.index)
        return {"FINISHED"}


class PROCBAKE_PT_panel(bpy.types.Panel):
    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = "procbake"
    bl_label = "procbake"

    @classmethod
    def poll(cls, context):
        return context.space_data and context.space_data.tree_type == "ShaderNodeTree"

    def draw(self, context):
        s = context.scene.procbake
        lay = self.layout
        _, node = active_image_node(context)
        lay.label(text="Image: " + (node.image.name if node else "(select an Image Texture node)"))
        box = lay.box()
        box.label(text="Materials (colour table when more than one)")
        for i, m in enumerate(s.materials):
            row = box.row(align=True)
            if len(s.materials) > 1:
                row.prop(m, "match", text="")
            row.prop(m, "function", text="")
            row.prop(m, "coef")
            row.operator("procbake.material_remove", text="", icon="X").index = i
        box.operator("procbake.material_add", icon="ADD")
        col = lay.column()
        for k in ("interpolation", "blend", "scale", "r_min", "H", "lacunarity", "octaves", "lut_size",
                  "lut_period", "seed", "maps", "result"):
            col.prop(s, k)
        row = lay.row()
        row.operator("procbake.submit", icon="RENDER_STILL")
        row.operator("procbake.cancel", icon="CANCEL")
        if s.status:
            lay.prop(s, "progress", text=s.status[:60])


CLASSES = (ProcbakeMaterial, ProcbakeSettings, PROCBAKE_OT_submit, PROCBAKE_OT_cancel, PROCBAKE_OT_material_add,
           PROCBAKE_OT_material_remove, PROCBAKE_PT_panel)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.procbake = bpy.props.PointerProperty(type=ProcbakeSettings)
    jobs.on("update", _update)


def unregister():
    del bpy.types.Scene.procbake
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
