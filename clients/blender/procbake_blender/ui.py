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
    """Loads (or reloads) an image with colour space `kind`; data images never convert.
    In a saved .blend the image keeps a relative path ("//procbake/…"), so the folder
    can move with the file."""
    img = bpy.data.images.load(path, check_existing=True)
    img.reload()
    img.colorspace_settings.name = colorspace(kind)
    if name:
        img.name = name
    if bpy.data.filepath:
        try:
            img.filepath = bpy.path.relpath(path)
        except ValueError:  # another drive (Windows): keep it absolute
            pass
    return img


def load_artifacts_steps(folder, tag, out):
    """Generator: loads what the add-on uses from a downloaded job folder into `out`
    ({"report", "refined", "height", "normal", "offsets", "materials", "lut_*"}, those
    present), one image per step."""
    with open(os.path.join(folder, "report.json")) as f:
        out["report"] = json.load(f)
    p = lambda *n: os.path.join(folder, *n)  # noqa: E731
    todo = []
    if os.path.exists(p("refined.exr")):
        todo.append(("refined", p("refined.exr"), "linear", "%s refined" % tag))
    for k in ("height", "normal"):
        if os.path.exists(p(k + ".exr")):
            todo.append((k, p(k + ".exr"), "data", "%s %s" % (tag, k)))
    if os.path.exists(p("luts", "offsets.png")):
        todo.append(("offsets", p("luts", "offsets.png"), "data", "%s offsets" % tag))
    if os.path.exists(p("pov", "materials.png")):
        todo.append(("materials", p("pov", "materials.png"), "data", "%s materials" % tag))
    if os.path.isdir(p("luts")):
        for f in sorted(os.listdir(p("luts"))):
            if f.startswith("lut_") and f.endswith(".exr"):
                stem = f[:-4]
                key = "lut_f_" + stem.split("_")[2] if stem.startswith("lut_f_") else stem
                todo.append((key, p("luts", f), "data", "%s %s" % (tag, stem)))
    for key, path, kind, name in todo:
        yield
        out[key] = load_image(path, kind, name)


def load_artifacts(folder, tag):
    """All of load_artifacts_steps at once."""
    out = {}
    for _ in load_artifacts_steps(folder, tag, out):
        pass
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
           "interpolation": {"mode": settings.interpolation, "wrap": settings.wrap, "r_min": settings.r_min,
                             "scale": settings.s_r, "H": settings.H, "lacunarity": settings.lacunarity,
                             "octaves": settings.octaves},
           "materials": mats,
           "blend": {"mode": settings.blend},
           "lut": {"size": int(settings.lut_size)},
           "outputs": ["refined", "luts", "pov"] + (["height", "normal"] if settings.maps else []),
           "seed": settings.seed}
    # Period 0: the key is left out and the engine's default applies (SPEC §5: the texture's
    # size with wrap repeat, else at least 64 texels per axis).
    if settings.period > 0:
        job["period"] = float("%.6g" % settings.period)  # both axes; Blender floats are float32
    # A quality budget picks the LUT size and octave counts itself (docs/accuracy.md).
    if settings.max_rmse > 0:
        job["quality"] = {"max_rmse": float("%.6g" % settings.max_rmse)}
        del job["lut"]["size"]
    return job


def _linear_to_srgb(rgb):
    return [12.92 * c if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055 for c in rgb[:3]]


def selected_image_nodes(context):
    """(material, [image nodes]): the selected Image Texture nodes of the active material,
    else the active (or first) one."""
    mat, node = active_image_node(context)
    if not mat or not mat.use_nodes:
        return mat, []
    sel = [n for n in mat.node_tree.nodes if n.type == "TEX_IMAGE" and n.image and n.select]
    return mat, sel if len(sel) > 1 else ([node] if node else [])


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
    gen = insert_rebuild_steps(mat, node, loaded, snap)
    try:
        while True:
            next(gen)
    except StopIteration as e:
        return e.value


def insert_rebuild_steps(mat, node, loaded, snap=0.0, tag=None):
    """Generator form of insert_rebuild (the node building split into steps); its return
    value is the group node. The group is named per bake (`tag`: the job id), so a rebake
    never replaces the group an earlier material uses."""
    imgs = dict(loaded)
    imgs["texture"] = node.image
    node.interpolation = "Closest"
    name = "%s %s" % (rebuild.GROUP_PREFIX, node.image.name) + (" %s" % tag if tag else "")
    group = yield from rebuild.build_rebuild_group_steps(loaded["report"], imgs, name=name)
    yield
    nt = mat.node_tree
    coord = nt.nodes.new("ShaderNodeTexCoord")
    gnode = nt.nodes.new("ShaderNodeGroup")
    gnode.node_tree = group
    yield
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
    coef: bpy.props.FloatProperty(name="Coef", default=0.8, min=0.0, max=1.0)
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
    wrap: bpy.props.EnumProperty(name="Wrap", default="clamp",
                                 items=[(k, k, "") for k in ("clamp", "repeat", "mirror")],
                                 description="Corners outside the texture: repeat tiles, clamp and mirror do not")
    s_r: bpy.props.FloatProperty(name="s_r", default=1.0, min=0.001, max=64.0,
                                 description="Scale of the fractal weights' noise R (SPEC §5: about 1 at 4x)")
    period: bpy.props.FloatProperty(name="Period", default=0.0, min=0.0, max=65536.0,
                                    description="Period of the functions in texels; 0: the engine's default "
                                                "(the texture's size with repeat, else at least 64)")
    max_rmse: bpy.props.FloatProperty(name="Quality budget (RMSE)", default=0.0, min=0.0, max=1.0, precision=4,
                                      description="0: off. Else the engine picks the LUT size and octaves whose "
                                                  "error against the converged reference stays within this RMSE")
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0)
    maps: bpy.props.BoolProperty(name="Height and normal maps", default=True)
    result: bpy.props.EnumProperty(name="Result", default="REBUILD",
                                   items=[("SWAP", "Swap image", "Replace the image with the refined bake"),
                                          ("REBUILD", "Rebuild node tree", "Rebuild the refinement at render time")])
    status: bpy.props.StringProperty(name="Status", default="")
    progress: bpy.props.FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    folder: bpy.props.StringProperty(name="Folder", default="")
    warning: bpy.props.StringProperty(name="Warning", default="")


_current = {"job": None, "jobs": []}


def describe(job):
    """One line for the panel: state, progress and ETA, or the error."""
    text = job.state
    if job.state == "running":
        text += " %d%%" % round(job.progress * 100)
        eta = job.eta_s()
        if eta is not None:
            text += " · ETA %s" % ("%.0f s" % eta if eta < 90 else "%.1f min" % (eta / 60))
    if job.error:
        text += ": " + job.error
    return text


def _update(job):
    s = bpy.context.scene.procbake
    batch = _current["jobs"] or [job]
    if len(batch) > 1:
        done = sum(j.state in ("succeeded", "failed", "canceled") and j.applying is None for j in batch)
        failed = [j for j in batch if j.state in ("failed", "canceled")]
        s.status = "batch %d/%d done%s · %s" % (done, len(batch), ", %d failed" % len(failed) if failed else "",
                                              describe(job))
        s.progress = sum(j.progress for j in batch) / len(batch)
    else:
        s.status = describe(job) + (" (%s)" % job.job_id if job.job_id else "")
        s.progress = job.progress


class PROCBAKE_OT_submit(bpy.types.Operator):
    bl_idname = "procbake.submit"
    bl_label = "Bake with procbake"
    bl_description = ("Submit the selected image textures (or the active one) to the procbaked server, "
                      "one job each, as one batch (runs in the background)")

    def execute(self, context):
        from . import prefs
        mat, nodes = selected_image_nodes(context)
        if not nodes:
            self.report({"ERROR"}, "procbake: select an Image Texture node with an image")
            return {"CANCELLED"}
        s = context.scene.procbake
        if not s.materials:
            s.materials.add()
        p = prefs(context)
        job_doc = build_job(s)
        base, warning = jobs.results_base(p.download_dir)
        if warning:
            self.report({"WARNING"}, "procbake: " + warning)
        s.warning = warning
        mat_name, result = mat.name, s.result
        batch = []
        for node in nodes:
            # {job_id} is filled in once the server has answered: one folder per bake.
            folder = os.path.join(base, "%s-{job_id}" % bpy.path.clean_name(node.image.name))
            batch.append(jobs.submit(p.server_url, p.token, job_doc, {"texture": image_bytes(node.image)}, folder,
                                     _on_done(mat_name, node.name, result)))
        _current["jobs"] = batch
        _current["job"] = batch[0]
        s.status, s.progress = "submitting %d job(s)" % len(batch), 0.0
        return {"FINISHED"}


def _on_done(mat_name, node_name, result):
    def done(job):
        # Main thread, in steps (jobs.drain advances this generator a little per call).
        loaded = {}
        yield from load_artifacts_steps(job.folder, job.job_id, loaded)
        bpy.context.scene.procbake.folder = job.folder
        m = bpy.data.materials.get(mat_name)  # the node may be gone: look it up again
        n = m.node_tree.nodes.get(node_name) if m else None
        if n is None:
            return
        if result == "SWAP":
            swap_image(n, loaded["refined"])
        else:
            yield from insert_rebuild_steps(m, n, loaded, tag=job.job_id)
    return done


class PROCBAKE_OT_cancel(bpy.types.Operator):
    bl_idname = "procbake.cancel"
    bl_label = "Cancel"

    def execute(self, context):
        for j in _current["jobs"] or ([_current["job"]] if _current["job"] else []):
            jobs.cancel(j)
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
        for k in ("interpolation", "wrap", "blend", "scale", "r_min", "s_r", "H", "lacunarity", "octaves",
                  "lut_size", "period", "max_rmse", "seed", "maps", "result"):
            col.prop(s, k)
        if not bpy.data.filepath:
            lay.label(text="Unsaved .blend: results go to the preferences' folder", icon="ERROR")
        row = lay.row()
        row.operator("procbake.submit", icon="RENDER_STILL")
        row.operator("procbake.cancel", icon="CANCEL")
        if s.status:
            lay.prop(s, "progress", text=s.status[:80])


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
