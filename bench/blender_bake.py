# Blender peer for bench/peers.py (issue 6): a headless Cycles CPU bake of the material
# procbake's peer job describes — an image texture blended with a Musgrave fBm through a
# Noise texture (eq. 4: T = tex·(1 − c·f2) + f·c·f2 with f = tex·(0.5 + fbm) tinted, f2 =
# noise) — on a UV-mapped unit plane, Emission shader, EMIT bake, 1 sample, to a size²
# image. Facts from shared/notes/blender.md: Standard view transform, Non-Color where no
# conversion is wanted, bake machinery dominates the cost.
#   blender -b --factory-startup -P bench/blender_bake.py -- TEXTURE SIZE OUT.png [THREADS]
# Prints "blender_bake_seconds S" (the bake call) and "blender_total_seconds S".
import sys
import time

import bpy

t_start = time.time()
argv = sys.argv[sys.argv.index("--") + 1:]
texture, size, out = argv[0], int(argv[1]), argv[2]
threads = int(argv[3]) if len(argv) > 3 else 0

scene = bpy.context.scene
for ob in list(bpy.data.objects):
    bpy.data.objects.remove(ob, do_unlink=True)
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 1
scene.cycles.use_denoising = False
scene.view_settings.view_transform = "Standard"
if threads > 0:
    scene.render.threads_mode = "FIXED"
    scene.render.threads = threads

bpy.ops.mesh.primitive_plane_add(size=1.0)
plane = bpy.context.active_object
mat = bpy.data.materials.new("peer")
mat.use_nodes = True
nt = mat.node_tree
for n in list(nt.nodes):
    nt.nodes.remove(n)
out_node = nt.nodes.new("ShaderNodeOutputMaterial")
emit = nt.nodes.new("ShaderNodeEmission")
tex = nt.nodes.new("ShaderNodeTexImage")
tex.image = bpy.data.images.load(texture)
tex.interpolation = "Linear"
coord = nt.nodes.new("ShaderNodeTexCoord")
# f: Musgrave fBm, 6 octaves (detail 5 → octaves 0…5), lacunarity 2, dimension 1.
mus = nt.nodes.new("ShaderNodeTexMusgrave")
mus.musgrave_type = "FBM"
mus.inputs["Scale"].default_value = 16.0
mus.inputs["Detail"].default_value = 5.0
mus.inputs["Dimension"].default_value = 1.0
mus.inputs["Lacunarity"].default_value = 2.0
# f2: Noise texture (3 octaves), scaled like procbake's f2.
noise = nt.nodes.new("ShaderNodeTexNoise")
noise.inputs["Scale"].default_value = 4.0
noise.inputs["Detail"].default_value = 2.0
# tint: f = tex · (0.5 + fbm)
add = nt.nodes.new("ShaderNodeMath")
add.operation = "ADD"
add.inputs[1].default_value = 0.5
tint = nt.nodes.new("ShaderNodeMixRGB")
tint.blend_type = "MULTIPLY"
tint.inputs["Fac"].default_value = 1.0
# c·f2 with c = 0.5
cf2 = nt.nodes.new("ShaderNodeMath")
cf2.operation = "MULTIPLY"
cf2.inputs[1].default_value = 0.5
mix = nt.nodes.new("ShaderNodeMixRGB")
mix.blend_type = "MIX"
L = nt.links
L.new(coord.outputs["UV"], tex.inputs["Vector"])
L.new(coord.outputs["UV"], mus.inputs["Vector"])
L.new(coord.outputs["UV"], noise.inputs["Vector"])
L.new(mus.outputs[0], add.inputs[0])
L.new(tex.outputs["Color"], tint.inputs["Color1"])
L.new(add.outputs[0], tint.inputs["Color2"])
L.new(noise.outputs["Fac"], cf2.inputs[0])
L.new(cf2.outputs[0], mix.inputs["Fac"])
L.new(tex.outputs["Color"], mix.inputs["Color1"])
L.new(tint.outputs["Color"], mix.inputs["Color2"])
L.new(mix.outputs["Color"], emit.inputs["Color"])
L.new(emit.outputs["Emission"], out_node.inputs["Surface"])

img = bpy.data.images.new("bake", width=size, height=size, float_buffer=False)
target = nt.nodes.new("ShaderNodeTexImage")
target.image = img
nt.nodes.active = target
plane.data.materials.append(mat)
bpy.context.view_layer.objects.active = plane
plane.select_set(True)

t0 = time.time()
bpy.ops.object.bake(type="EMIT", margin=0)
bake_s = time.time() - t0
img.filepath_raw = out
img.file_format = "PNG"
img.save()
print("blender_bake_seconds %.4f" % bake_s)
print("blender_total_seconds %.4f" % (time.time() - t_start))
