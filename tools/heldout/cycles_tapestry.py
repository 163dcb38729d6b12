"""A held-out textile set made by another renderer: Blender's Cycles path tracer.

Run by `cargo xtask heldout` (which installs Blender as a Python module, `bpy`, and
solves the press with our own solver first); not by hand in the normal course. It writes
a dataset in the NeRF-synthetic layout Selvedge reads (transforms_<split>.json, RGBA
PNGs, camera_angle_x, c2w in OpenGL axes, the scene box in "aabb"):

- train/, test/: the tapestry at rest, from cameras spread over its front;
- deformed_test/: the test cameras, the sheet displaced by the press field given with
  --press (DESIGN §8 CSV), its normals and shading Cycles' own.

Nothing here shares code with Selvedge's generator: the weave is Blender's procedural
textures (brick, wave, noise and Voronoi through a colour ramp, with bump), the cloth is a
Principled BSDF with sheen, the light an area light and a grey world, all path traced with
Cycles and denoised.
"""

import argparse
import csv
import json
import math
import os
import random

import bpy  # noqa: E402  (bpy first: it puts Blender's own modules on the path)
import addon_utils  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402


def parse():
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--params", required=True, help="JSON: sheet size and origin, resolution, view counts, seed")
    p.add_argument("--press", required=True, help="displacement field CSV (s_m,t_m,u_s_m,u_t_m,u_n_m)")
    return p.parse_args()


def read_field(path):
    """The CSV's nodes as a regular grid: (s values, t values, {(i, j): (u_s, u_t, u_n)})."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.append(tuple(float(r[k]) for k in ("s_m", "t_m", "u_s_m", "u_t_m", "u_n_m")))
    ss = sorted({r[0] for r in rows})
    ts = sorted({r[1] for r in rows})
    si = {s: i for i, s in enumerate(ss)}
    ti = {t: j for j, t in enumerate(ts)}
    grid = {(si[r[0]], ti[r[1]]): r[2:] for r in rows}
    if len(grid) != len(ss) * len(ts):
        raise SystemExit(f"{path}: not a full grid ({len(grid)} nodes for {len(ss)} × {len(ts)})")
    return ss, ts, grid


def sample_field(field, s, t):
    """Bilinear interpolation of the field at (s, t), clamped to its extent."""
    ss, ts, grid = field

    def locate(vals, x):
        x = min(max(x, vals[0]), vals[-1])
        for i in range(len(vals) - 1):
            if x <= vals[i + 1]:
                return i, (x - vals[i]) / (vals[i + 1] - vals[i])
        return len(vals) - 2, 1.0

    i, fs = locate(ss, s)
    j, ft = locate(ts, t)
    out = []
    for c in range(3):
        a = grid[(i, j)][c] * (1 - fs) + grid[(i + 1, j)][c] * fs
        b = grid[(i, j + 1)][c] * (1 - fs) + grid[(i + 1, j + 1)][c] * fs
        out.append(a * (1 - ft) + b * ft)
    return out


def sheet_mesh(params, field):
    """The sheet as a grid mesh over (s, t) with UVs, displaced by `field` when given."""
    w, h = params["width_m"], params["height_m"]
    ox, oy, oz = params["origin_m"]
    nx, ny = 160, 120
    verts, uvs = [], []
    for j in range(ny + 1):
        for i in range(nx + 1):
            s, t = w * i / nx, h * j / ny
            u = sample_field(field, s, t) if field else (0.0, 0.0, 0.0)
            # s along +x, t along +y, the normal s × t along +z.
            verts.append((ox + s + u[0], oy + t + u[1], oz + u[2]))
            uvs.append((s / w, t / h))
    faces = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            faces.append((a, a + 1, a + nx + 2, a + nx + 1))
    mesh = bpy.data.meshes.new("sheet")
    mesh.from_pydata(verts, [], faces)
    uv = mesh.uv_layers.new(name="uv")
    for poly in mesh.polygons:
        poly.use_smooth = True
        for li in poly.loop_indices:
            uv.data[li].uv = uvs[mesh.loops[li].vertex_index]
    mesh.update()
    return mesh


def tapestry_material():
    """A woven look from Blender's procedural textures, on a sheen cloth BSDF."""
    m = bpy.data.materials.new("tapestry")
    m.use_nodes = True
    nt = m.node_tree
    n = nt.nodes
    links = nt.links
    bsdf = n["Principled BSDF"]
    coord = n.new("ShaderNodeTexCoord")
    mapping = n.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (1.2, 0.9, 1.0)
    links.new(coord.outputs["UV"], mapping.inputs["Vector"])
    brick = n.new("ShaderNodeTexBrick")
    brick.inputs["Scale"].default_value = 60.0
    brick.inputs["Mortar Size"].default_value = 0.015
    brick.inputs["Color1"].default_value = (0.8, 0.8, 0.8, 1)
    brick.inputs["Color2"].default_value = (0.55, 0.55, 0.55, 1)
    wave = n.new("ShaderNodeTexWave")
    wave.inputs["Scale"].default_value = 3.0
    wave.inputs["Distortion"].default_value = 4.0
    wave.inputs["Detail"].default_value = 3.0
    voronoi = n.new("ShaderNodeTexVoronoi")
    voronoi.inputs["Scale"].default_value = 7.0
    noise = n.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 140.0
    for t in (brick, wave, voronoi, noise):
        links.new(mapping.outputs["Vector"], t.inputs["Vector"])
    # Motif: wave bands broken by Voronoi cells, through a tapestry palette.
    mix = n.new("ShaderNodeMath")
    mix.operation = "MULTIPLY_ADD"
    links.new(wave.outputs["Fac"], mix.inputs[0])
    mix.inputs[1].default_value = 0.7
    links.new(voronoi.outputs["Distance"], mix.inputs[2])
    ramp = n.new("ShaderNodeValToRGB")
    e = ramp.color_ramp.elements
    e[0].position, e[0].color = 0.15, (0.35, 0.06, 0.05, 1)
    e[1].position, e[1].color = 0.85, (0.85, 0.7, 0.35, 1)
    mid = e.new(0.45)
    mid.color = (0.12, 0.22, 0.35, 1)
    mid2 = e.new(0.65)
    mid2.color = (0.2, 0.4, 0.22, 1)
    links.new(mix.outputs["Value"], ramp.inputs["Fac"])
    # The weave modulates the motif's colour; fine noise is the fibres.
    weave = n.new("ShaderNodeMixRGB")
    weave.blend_type = "MULTIPLY"
    weave.inputs["Fac"].default_value = 1.0
    links.new(ramp.outputs["Color"], weave.inputs["Color1"])
    links.new(brick.outputs["Color"], weave.inputs["Color2"])
    links.new(weave.outputs["Color"], bsdf.inputs["Base Color"])
    bump = n.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = 0.25
    height = n.new("ShaderNodeMath")
    height.operation = "ADD"
    links.new(brick.outputs["Fac"], height.inputs[0])
    links.new(noise.outputs["Fac"], height.inputs[1])
    links.new(height.outputs["Value"], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    bsdf.inputs["Roughness"].default_value = 0.85
    bsdf.inputs["Sheen Weight"].default_value = 0.6
    bsdf.inputs["Sheen Roughness"].default_value = 0.4
    return m


def look_at(eye, target, up=Vector((0, 1, 0))):
    """Camera-to-world of a camera at `eye` looking at `target` (−z forward, +y up)."""
    back = (eye - target).normalized()
    right = up.cross(back).normalized()
    cam_up = back.cross(right)
    m = Matrix.Identity(4)
    for r in range(3):
        m[r][0], m[r][1], m[r][2], m[r][3] = right[r], cam_up[r], back[r], eye[r]
    return m


def cameras(rng, n):
    out = []
    for _ in range(n):
        az = math.radians(rng.uniform(-55, 55))
        el = math.radians(rng.uniform(-35, 40))
        r = rng.uniform(2.0, 2.6)
        eye = Vector((r * math.sin(az) * math.cos(el), r * math.sin(el), r * math.cos(az) * math.cos(el)))
        target = Vector((rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0))
        out.append(look_at(eye, target))
    return out


def render_split(out, split, mats, angle_x, aabb):
    cam = bpy.context.scene.camera
    os.makedirs(os.path.join(out, split), exist_ok=True)
    frames = []
    for k, m in enumerate(mats):
        cam.matrix_world = m
        name = f"r_{k:03d}"
        bpy.context.scene.render.filepath = os.path.join(out, split, name + ".png")
        bpy.ops.render.render(write_still=True)
        frames.append({"file_path": f"./{split}/{name}", "transform_matrix": [list(row) for row in m]})
    with open(os.path.join(out, f"transforms_{split}.json"), "w") as f:
        json.dump({"camera_angle_x": angle_x, "aabb": aabb, "frames": frames}, f, indent=1)


def main():
    a = parse()
    params = json.load(open(a.params))
    addon_utils.enable("cycles")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("cycles")
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = params.get("samples", 96)
    scene.cycles.use_denoising = True
    scene.cycles.seed = params["seed"]
    scene.render.film_transparent = True
    scene.render.resolution_x = scene.render.resolution_y = params["res"]
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "8"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    world = bpy.data.worlds.new("gallery")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.45, 0.45, 0.45, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    scene.world = world
    light = bpy.data.lights.new("area", type="AREA")
    light.size = 1.2
    light.energy = 160.0
    lo = bpy.data.objects.new("area", light)
    lo.matrix_world = look_at(Vector((-1.3, 1.5, 2.2)), Vector((0, 0, 0)))
    scene.collection.objects.link(lo)
    cam_data = bpy.data.cameras.new("camera")
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.angle_x = params["camera_angle_x"]
    cam_data.clip_start = 0.05
    cam = bpy.data.objects.new("camera", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    material = tapestry_material()

    rng = random.Random(params["seed"])
    train = cameras(rng, params["train_views"])
    test = cameras(rng, params["test_views"])
    aabb = params["aabb"]

    rest = bpy.data.objects.new("sheet", sheet_mesh(params, None))
    rest.data.materials.append(material)
    scene.collection.objects.link(rest)
    render_split(a.out, "train", train, params["camera_angle_x"], aabb)
    render_split(a.out, "test", test, params["camera_angle_x"], aabb)
    bpy.data.objects.remove(rest)

    pressed = bpy.data.objects.new("sheet", sheet_mesh(params, read_field(a.press)))
    pressed.data.materials.append(material)
    scene.collection.objects.link(pressed)
    render_split(a.out, "deformed_test", test, params["camera_angle_x"], aabb)


if __name__ == "__main__":
    main()
