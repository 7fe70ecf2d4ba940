"""Runs inside `blender -b --factory-startup -P blender_inside.py -- ARGS.json` (see
blender_test.py): installs the add-on from its zip, submits the bundled sample through the
panel's operator against a real procbaked, waits (draining on the main thread, as timers do
not fire in background mode), checks the loaded images and the rebuild node tree, renders
the rebuilt material with Cycles on an orthographic plane and compares it with the bake.
Writes its findings to ARGS["result"] as JSON."""
import json
import math
import os
import sys
import time
import traceback
import types

import bpy
import numpy as np

args = json.load(open(sys.argv[sys.argv.index("--") + 1]))
result = {"checks": [], "failures": []}


def check(cond, what):
    (result["checks"] if cond else result["failures"]).append(what)
    if not cond:
        print("FAIL", what, flush=True)


def pixels(img):
    a = np.empty(img.size[0] * img.size[1] * img.channels, dtype=np.float32)
    img.pixels.foreach_get(a)
    return a.reshape(img.size[1], img.size[0], img.channels)


def srgb_to_linear(a):
    a = a.astype(np.float64)
    return np.where(a <= 0.04045, a / 12.92, ((a + 0.055) / 1.055) ** 2.4)


def install_addon(ctx):
    """Installs and enables the add-on from its zip; points its preferences at the daemon."""
    bpy.ops.preferences.addon_install(filepath=args["zip"], overwrite=True)
    bpy.ops.preferences.addon_enable(module="procbake_blender")
    import procbake_blender
    from procbake_blender import jobs, ui
    p = procbake_blender.prefs()
    p.server_url, p.token, p.download_dir = args["server"], args["token"], args["downloads"]
    ctx.jobs, ctx.ui, ctx.p = jobs, ui, p


def build_scene(ctx):
    """A 1×1 plane with UVs = xy and a material whose Base Color is the sample texture."""
    ui = ctx.ui
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    scene = bpy.context.scene
    mesh = bpy.data.meshes.new("plane")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop in mesh.loops:
        co = mesh.vertices[loop.vertex_index].co
        uv.data[loop.index].uv = (co.x, co.y)
    plane = bpy.data.objects.new("plane", mesh)
    scene.collection.objects.link(plane)
    bpy.context.view_layer.objects.active = plane
    mat = bpy.data.materials.new("sample")
    mat.use_nodes = True
    plane.data.materials.append(mat)
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(args["texture"])
    tex.image.colorspace_settings.name = ui.colorspace("srgb")
    bsdf = nt.nodes["Principled BSDF"]
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nt.nodes.active = tex
    ctx.scene, ctx.nt, ctx.tex, ctx.bsdf = scene, nt, tex, bsdf


def panel_settings(ctx):
    """The panel's settings from the sample job; the job the panel builds from them."""
    ui, scene = ctx.ui, ctx.scene
    job = json.load(open(args["job"]))
    s = scene.procbake
    for m in job["materials"]:
        e = s.materials.add()
        e.function, e.coef = m["function"], m["coef"]
        hexs = m["match"]
        e.match = [((int(hexs[i:i + 2], 16) / 255 + 0.055) / 1.055) ** 2.4 if int(hexs[i:i + 2], 16) / 255 > 0.04045
                   else int(hexs[i:i + 2], 16) / 255 / 12.92 for i in (1, 3, 5)]
    ip = job["interpolation"]
    s.interpolation, s.r_min, s.H, s.lacunarity, s.octaves = ip["mode"], ip["r_min"], ip["H"], ip["lacunarity"], ip["octaves"]
    s.blend = job["blend"]["mode"]
    s.scale = job["output"]["scale"]
    s.lut_size = "256"  # the panel's sizes are powers of two; the sample job gives a density
    s.wrap, s.s_r = ip["wrap"], ip["scale"]
    s.seed = job["seed"]
    s.result = "REBUILD"
    # Period 0 (the panel's default): no period key at all, the engine's default applies.
    sent = ui.build_job(s)
    check("period" not in sent and "period" not in sent["lut"], "period 0 sends no period: %s" % sent["lut"])
    s.max_rmse = 0.01
    q = ui.build_job(s)
    check(q.get("quality") == {"max_rmse": 0.01} and "size" not in q["lut"], "quality budget sent: %s" % q.get("quality"))
    s.max_rmse = 0.0
    s.period = 8.0
    sent = ui.build_job(s)
    check([m["match"] for m in sent["materials"]] == [m["match"] for m in job["materials"]],
          "panel colours round-trip to the job's hex colours: %s" % [m["match"] for m in sent["materials"]])
    check(sent["interpolation"]["wrap"] == ip["wrap"] and sent["interpolation"]["scale"] == ip["scale"]
          and sent.get("period") == 8.0 and "period" not in sent["lut"],
          "wrap, s_r and the top-level period sent: %s %s" % (sent["interpolation"], sent.get("period")))
    ctx.s = s


def eta(ctx):
    """ETA: extrapolated from the progress since running began (closed form: 10 s for 25 %)."""
    jobs, ui = ctx.jobs, ctx.ui
    probe = jobs.Job("probe", "", "", {}, {}, "", None)
    probe.state, probe.progress, probe.running_since = "running", 0.25, time.monotonic() - 10.0
    eta = probe.eta_s()
    check(eta is not None and 30.0 <= eta < 31.0 and "ETA 3" in ui.describe(probe),
          "ETA after 10 s at 25 %%: %s (%s)" % (eta, ui.describe(probe)))


def first_bake(ctx):
    """Submit through the operator: it must return at once (the work is on a thread).
    Returns whether the bake succeeded (the later steps need its results)."""
    jobs, ui, s = ctx.jobs, ctx.ui, ctx.s
    t0 = time.monotonic()
    r = bpy.ops.procbake.submit()
    t_submit = time.monotonic() - t0
    check(r == {"FINISHED"}, "submit operator: %s" % r)
    check(t_submit < 1.0, "submit operator returned in %.3f s (the UI must not block)" % t_submit)
    result["submit_operator_s"] = t_submit
    job_obj = ui._current["job"]
    state = jobs.wait(job_obj, timeout=args.get("timeout", 120))
    result["bake_wall_s"] = time.monotonic() - t0
    check(state == "succeeded", "job state %s: %s" % (state, job_obj.error))
    if state != "succeeded":
        return False
    check(bool(job_obj.job_id), "job id recorded")
    check(s.status.startswith("succeeded"), "panel status shows the outcome: %r" % s.status)
    folder = job_obj.folder
    check(os.path.isfile(os.path.join(folder, "refined.exr")), "refined.exr downloaded")
    # Unsaved .blend: the preferences' folder, a warning, never Blender's temp folder.
    check(not bpy.data.filepath and folder.startswith(os.path.abspath(args["downloads"]) + os.sep),
          "unsaved file: results in the preferences' folder: %s" % folder)
    check(not (bpy.app.tempdir and folder.startswith(bpy.app.tempdir)), "results never in Blender's temp folder")
    check("not saved" in s.warning, "unsaved file: the panel warns: %r" % s.warning)
    check(os.path.basename(folder).endswith("-" + job_obj.job_id), "one folder per bake, named with the job id: %s" % folder)
    result["apply_ticks"] = job_obj.apply_ticks
    result["apply_max_tick_s"] = job_obj.apply_max_tick_s
    result["apply_steps_ms"] = [round(x * 1000, 1) for x in job_obj.apply_steps]
    check(job_obj.apply_ticks >= 5, "applying took %d drain ticks (split, not one freeze)" % job_obj.apply_ticks)
    check(not [f for f in os.listdir(os.path.dirname(folder)) if ".partial-" in f], "no partial download folders")
    ctx.job_obj, ctx.folder = job_obj, folder
    return True


def images_and_tree(ctx):
    """Images and colour spaces; the rebuild tree replaced the texture's Color link."""
    ui, job_obj, nt, bsdf = ctx.ui, ctx.job_obj, ctx.nt, ctx.bsdf
    imgs = {i.name: i for i in bpy.data.images}
    tag = job_obj.job_id
    refined = imgs.get("%s refined" % tag)
    check(refined is not None and refined.colorspace_settings.name == ui.colorspace("linear"),
          "refined.exr loaded as linear")
    for stem in ("lut_r", "lut_f2", "offsets", "materials", "height", "normal"):
        im = imgs.get("%s %s" % (tag, stem))
        check(im is not None and im.colorspace_settings.name == ui.colorspace("data"), "%s loaded as Non-Color" % stem)

    # The rebuild tree replaced the texture's Color link.
    groups = [g for g in bpy.data.node_groups if g.name.startswith("procbake rebuild")]
    check(len(groups) == 1, "one rebuild group: %s" % [g.name for g in groups])
    g = groups[0]
    result["group_nodes"] = len(g.nodes)
    gnode = [n for n in nt.nodes if n.type == "GROUP" and n.node_tree == g]
    check(len(gnode) == 1, "group node inserted in the material")
    links = [l for l in nt.links if l.to_socket == bsdf.inputs["Base Color"]]
    check(links and links[0].from_node == gnode[0], "Base Color now comes from the rebuild group")
    kinds = {n.bl_idname for n in g.nodes}
    check("ShaderNodeTexImage" in kinds and "ShaderNodeMath" in kinds, "group holds image and math nodes")
    lut_nodes = [n for n in g.nodes if n.bl_idname == "ShaderNodeTexImage" and n.image and "lut_" in n.image.name]
    check(lut_nodes and all(n.interpolation == "Linear" and n.extension == "REPEAT" for n in lut_nodes),
          "LUT tiles sampled Linear + Repeat")
    ctx.refined, ctx.gnode = refined, gnode


def render_and_compare(ctx):
    """Render the rebuilt colour (Emission) on an orthographic plane, one sample per pixel
    centre, Standard view, into a float EXR, and compare with the bake."""
    ui, scene, nt, gnode, folder, refined = ctx.ui, ctx.scene, ctx.nt, ctx.gnode, ctx.folder, ctx.refined
    gnode[0].inputs["Snap"].default_value = 1.0
    for link in list(nt.links):
        if link.to_node.type == "OUTPUT_MATERIAL":
            nt.links.remove(link)
    emit = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(gnode[0].outputs["Color"], emit.inputs["Color"])
    nt.links.new(emit.outputs["Emission"], nt.nodes["Material Output"].inputs["Surface"])
    rep = json.load(open(os.path.join(folder, "report.json")))
    OW, OH = rep["plan"]["output"]["width"], rep["plan"]["output"]["height"]
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = 1.0
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = (0.5, 0.5, 1.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 0.01
    scene.cycles.max_bounces = 0
    scene.render.resolution_x, scene.render.resolution_y = OW, OH
    scene.render.resolution_percentage = 100
    scene.render.dither_intensity = 0.0
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.exr_codec = "ZIP"
    out = os.path.join(args["downloads"], "render.exr")
    scene.render.filepath = out
    t0 = time.monotonic()
    bpy.ops.render.render(write_still=True)
    result["render_s"] = time.monotonic() - t0
    check(os.path.isfile(out), "render written")
    rend = pixels(bpy.data.images.load(out))[..., :3].astype(np.float64)
    ref_exr = pixels(refined)[..., :3].astype(np.float64)
    png = bpy.data.images.load(os.path.join(folder, "refined.png"))
    png.colorspace_settings.name = ui.colorspace("data")
    ref_png = srgb_to_linear(pixels(png)[..., :3])
    b = 2  # interior: away from the image border
    inner = (slice(b, OH - b), slice(b, OW - b))
    d_exr = np.abs(rend - ref_exr)[inner]
    d_png = np.abs(rend - ref_png)[inner]
    result["max_vs_exr"] = float(d_exr.max())
    result["rmse_vs_exr"] = float(math.sqrt((d_exr ** 2).mean()))
    result["max_vs_png16"] = float(d_png.max())
    result["rmse_vs_png16"] = float(math.sqrt((d_png ** 2).mean()))
    result["max_all_pixels_vs_png16"] = float(np.abs(rend - ref_png).max())
    idx = np.unravel_index(np.argmax(d_png.max(axis=2)), d_png.shape[:2])
    result["worst_pixel_png16"] = [int(idx[1]) + b, int(OH - 1 - (idx[0] + b))]
    check(result["max_vs_png16"] <= 1e-3, "render vs bake (16-bit PNG) max %.3g on interior pixels (target 1e-3)"
          % result["max_vs_png16"])


def rebake_in_saved_file(ctx):
    """Saved .blend, rebake: results beside the file with relative paths, in a new folder;
    the first bake's files and group stay as they were."""
    jobs, ui, nt, tex, folder = ctx.jobs, ctx.ui, ctx.nt, ctx.tex, ctx.folder
    import hashlib
    first_files = {}
    for base_, _, fs in os.walk(folder):
        for f_ in fs:
            with open(os.path.join(base_, f_), "rb") as fh:
                first_files[os.path.join(base_, f_)] = hashlib.sha256(fh.read()).hexdigest()
    proj = os.path.join(args["downloads"], "project")
    os.makedirs(proj)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(proj, "scene.blend"))
    nt.nodes.active = tex
    for n in nt.nodes:
        n.select = n == tex
    r = bpy.ops.procbake.submit()
    j3 = ui._current["job"]
    st3 = jobs.wait(j3, timeout=args.get("timeout", 120))
    check(st3 == "succeeded", "rebake in a saved file: %s %s" % (st3, j3.error))
    if st3 == "succeeded":
        check(j3.folder.startswith(os.path.join(proj, "procbake") + os.sep), "saved file: results beside it: %s" % j3.folder)
        check(j3.folder != folder, "the rebake has its own folder")
        im3 = bpy.data.images.get("%s refined" % j3.job_id)
        check(im3 is not None and im3.filepath.startswith("//procbake/"), "relative image path: %s" % (im3 and im3.filepath))
        changed = []
        for path, h in first_files.items():
            with open(path, "rb") as fh:
                if hashlib.sha256(fh.read()).hexdigest() != h:
                    changed.append(path)
        check(not changed, "the rebake overwrote none of the first bake's files: %s" % changed[:3])
        groups = sorted(g.name for g in bpy.data.node_groups if g.name.startswith("procbake rebuild"))
        check(len(groups) == 2, "two rebuild groups after the rebake: %s" % groups)


def batch_of_two(ctx):
    """Batch: two selected image nodes, one job each, as one batch."""
    jobs, ui, s, nt, tex = ctx.jobs, ctx.ui, ctx.s, ctx.nt, ctx.tex
    tex2 = nt.nodes.new("ShaderNodeTexImage")
    tex2.image = bpy.data.images.load(args["texture"], check_existing=False)
    for n in nt.nodes:
        n.select = n in (tex, tex2)
    s.result = "SWAP"
    r = bpy.ops.procbake.submit()
    batch = list(ui._current["jobs"])
    check(len(batch) == 2, "two selected image nodes: %d jobs" % len(batch))
    states = [jobs.wait(j, timeout=args.get("timeout", 120)) for j in batch]
    check(states == ["succeeded", "succeeded"], "batch states %s" % states)
    check(len({j.folder for j in batch}) == 2, "batch: one folder per job")
    check(s.status.startswith("batch 2/2 done"), "panel shows the batch: %r" % s.status)
    check(tex2.image.name.endswith("refined") and tex.image.name.endswith("refined"), "both images swapped")
    ctx.batch = batch


def cancel_from_blender(ctx):
    """Cancel: a larger job is canceled through the worker; the main thread stays free."""
    jobs, ui, s, p = ctx.jobs, ctx.ui, ctx.s, ctx.p
    big = ui.build_job(s)
    big["output"] = {"width": 2048, "height": 2048}
    folder2 = os.path.join(args["downloads"], "cancel")
    j2 = jobs.submit(p.server_url, p.token, big, {"texture": open(args["texture"], "rb").read()}, folder2,
                     lambda job: None)
    deadline = time.time() + 20
    while time.time() < deadline and j2.state not in ("running",):
        jobs.drain()
        time.sleep(0.05)
    jobs.cancel(j2)
    st2 = jobs.wait(j2, timeout=30)
    check(st2 == "canceled", "cancel from Blender: state %s (%s)" % (st2, j2.error))
    check(not os.path.exists(folder2), "a canceled job downloads nothing")


def cancel_keeps_finished_job(ctx):
    """The add-on's cancel only stops (DELETE ?keep=true, docs/api.md): sent for a job that
    has finished, it finds nothing to stop, and the job and its artifacts stay."""
    from procbake_blender.client import Client
    done = ctx.batch[0].job_id
    c = Client(ctx.p.server_url, ctx.p.token)
    check(c.cancel(done) is None, "cancel of a finished job: nothing to stop")
    check(c.status(done)["state"] == "succeeded", "a finished job outlives a cancel")
    check(len(c.artifacts(done)) > 0, "a finished job keeps its artifacts after a cancel")


def main():
    ctx = types.SimpleNamespace()
    install_addon(ctx)
    build_scene(ctx)
    panel_settings(ctx)
    eta(ctx)
    if not first_bake(ctx):
        return
    images_and_tree(ctx)
    render_and_compare(ctx)
    rebake_in_saved_file(ctx)
    batch_of_two(ctx)
    cancel_from_blender(ctx)
    cancel_keeps_finished_job(ctx)


try:
    main()
except Exception:
    result["failures"].append("exception: " + traceback.format_exc())
    print(traceback.format_exc(), flush=True)
with open(args["result"], "w") as f:
    json.dump(result, f, indent=1)
