"""Diagnose `no_tactile_signal` rejections: re-run a check tool's attempts (same backend, seeds, chunk order, one
fresh env) and record, at the end-of-close tactile capture the validity rule reads, where the object touches the
robot (link, contact points in the finger's pad image frame, forces), the grasp height vs the object's height,
and the per-pad deformed pixel counts.

    PYTHONPATH=$PWD .venv/bin/python scripts/diag_thin_contacts.py ../shared/ycb 037_scissors --attempts 48 \
        [--only 3,7] [--json out.json]      # root "proxy" for the stand-ins

(PYTHONPATH: a script's own folder comes first on sys.path, so without it the installed package is imported.)
Attempts run as one chunk in one fresh env, exactly as the check tool runs a collection's first chunk (<= 50).
Per attempt it prints the outcome, forces, prints, the object's z range; per rejected attempt every contact
(robot link, shapes, PhysX separations, points in the pad's image frame). The JSON adds, per pad, what the ray
caster sees out to 30 mm, where the object's surface (scan parts and PhysX hulls) lies around the pad box, the
fingertips in the object's frame and the planned grasp in the object's frame at planning time.

Image frame of a pad (mm): x = columns (|x| <= 10 imaged), y = up the image (+13.3 = fingertip end, -13.3 = hand
end), z = out of the gel (0 = gel face, < 0 behind it).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch

from maniskill_tactile import keys
from maniskill_tactile.collect.backends import make_backend
from maniskill_tactile.objects.catalog import get_spec
from maniskill_tactile.objects.check import collection_attempt_config
from maniskill_tactile.seeds import derive_seed
from maniskill_tactile.tactile.sensor import SIDES, pad_to_image


def contact_report(base) -> list[dict]:
    """Every contact between the object and a robot link, in the image frame of that finger's pad."""
    agent = base.agent
    pads = [p._bodies[0].entity for p in agent.pad_links]
    frames = [p.pose.to_transformation_matrix() for p in pads]
    obj = base.obj._bodies[0].entity
    robot_links = {lk._bodies[0].entity: lk.name for lk in agent.robot.get_links()}
    out = []
    dt = base.scene.px.timestep
    for c in base.scene.px.get_contacts():
        e0, e1 = c.bodies[0].entity, c.bodies[1].entity
        if e1 == obj and e0 in robot_links:
            link, sign = robot_links[e0], 1.0
        elif e0 == obj and e1 in robot_links:
            link, sign = robot_links[e1], -1.0
        else:
            continue
        if not c.points:
            continue
        side = 0 if "left" in link else 1
        m = frames[side]
        pos = np.array([p.position for p in c.points])
        imp = sign * np.sum([p.impulse for p in c.points], axis=0)
        at = pad_to_image((pos - m[:3, 3]) @ m[:3, :3], SIDES[side]) * 1000
        f_img = pad_to_image(imp @ m[:3, :3], SIDES[side]) / dt
        shapes = [type(sh).__name__ + (str(np.round(np.asarray(sh.half_size) * 1000, 1).tolist()) if hasattr(sh, "half_size") else "")
                  for sh in c.shapes]
        out.append(dict(link=link, n=len(c.points), shapes=shapes,
                        sep_mm=[round(float(p.separation) * 1000, 2) for p in c.points],
                        normal_img=np.round(pad_to_image(np.asarray(c.points[0].normal) @ m[:3, :3], SIDES[side]), 2).tolist(), force_N=float(np.linalg.norm(imp) / dt),
                        normal_into_gel_N=float(-f_img[2]),
                        pts_mm=np.round(at, 1).tolist(), world_z_mm=np.round(pos[:, 2] * 1000, 1).tolist()))
    return out


_SAMPLES = {}


def pad_tips(base) -> list:
    """The fingertip-end centre of each gel face, in the object's frame (mm)."""
    op = base.obj.pose.to_transformation_matrix()[0].cpu().numpy()
    out = []
    for pad in base.agent.pad_links:
        m = pad.pose.to_transformation_matrix()[0].cpu().numpy()
        tip = m @ np.array([0.0, 0.0, base.agent.PAD_HEIGHT / 2, 1.0])
        out.append(np.round(np.linalg.solve(op, tip)[:3] * 1000, 1).tolist())
    return out


def near_report(base) -> list[dict]:
    """Per pad: what the ray caster sees farther out (nearest distance, pixels within 3 mm) and where the object's
    surface lies around the pad box in its image frame (surface samples with |y| <= 15 mm, -6 <= z <= 4 mm)."""
    mesh = base.tactile._meshes[0]
    if "pts" not in _SAMPLES:
        _SAMPLES["pts"] = mesh.sample(40000)
    if "physx" not in _SAMPLES:
        import trimesh
        parts = []
        for sh in base.obj._bodies[0].get_collision_shapes():
            v = np.asarray(sh.get_vertices()) * np.asarray(sh.get_scale())
            lp = sh.get_local_pose().to_transformation_matrix()
            t = trimesh.Trimesh(v @ lp[:3, :3].T + lp[:3, 3], np.asarray(sh.get_triangles())).convex_hull
            parts.append(t)
        pm = trimesh.util.concatenate(parts)
        _SAMPLES["physx"] = pm.sample(60000)
        _SAMPLES["physx_n"] = len(parts)
        print("physx parts", len(parts), "physx bounds mm", np.round(pm.bounds * 1000, 1).tolist(),
              "tactile bounds mm", np.round(mesh.bounds * 1000, 1).tolist(), flush=True)
    far = base.tactile.distance_maps(base.obj, {s: 0.03 for s in SIDES})
    obj_pose = base.obj.pose.to_transformation_matrix()[0].cpu().numpy()
    out = []
    for side, pad in zip(SIDES, base.agent.pad_links, strict=True):
        m = pad.pose.to_transformation_matrix()[0].cpu().numpy()
        rel = np.linalg.solve(m, obj_pose)
        at = pad_to_image(_SAMPLES["pts"] @ rel[:3, :3].T + rel[:3, 3], side) * 1000
        band = at[(np.abs(at[:, 1]) <= 15) & (at[:, 2] >= -6) & (at[:, 2] <= 4)]
        d = far[side][0].cpu().numpy() * 1000
        fin = np.isfinite(d)
        inside = band[(np.abs(band[:, 0]) <= 10) & (np.abs(band[:, 1]) <= 40 / 3)]
        ph = pad_to_image(_SAMPLES["physx"] @ rel[:3, :3].T + rel[:3, 3], side) * 1000
        ph_in = ph[(np.abs(ph[:, 0]) <= 10) & (np.abs(ph[:, 1]) <= 40 / 3) & (ph[:, 2] > -6)]
        ph_edge = ph[(np.abs(ph[:, 0]) > 10) & (np.abs(ph[:, 0]) < 12) & (np.abs(ph[:, 1]) <= 40 / 3) & (ph[:, 2] > -6) & (ph[:, 2] < 4)]
        out.append(dict(
            side=side, nearest_mm=round(float(d[fin].min()), 2) if fin.any() else None,
            px_within_3mm=int((d < 3).sum()), px_within_1mm=int((d < 1).sum()),
            band_n=len(band), band_x=[round(float(band[:, 0].min()), 1), round(float(band[:, 0].max()), 1)] if len(band) else None,
            band_y=[round(float(band[:, 1].min()), 1), round(float(band[:, 1].max()), 1)] if len(band) else None,
            band_zmin=round(float(band[:, 2].min()), 2) if len(band) else None,
            inside_zmin=round(float(inside[:, 2].min()), 2) if len(inside) else None,
            inside_n=len(inside),
            physx_inside_zmin=round(float(ph_in[:, 2].min()), 2) if len(ph_in) else None,
            physx_edge_zmin=round(float(ph_edge[:, 2].min()), 2) if len(ph_edge) else None,
        ))
    return out


def check_attempts_parser(only_help: str) -> argparse.ArgumentParser:
    """ROOT OBJECT_ID [--attempts N] [--only I,J] [--override KEY=VALUE]: the check tool's attempts of one object."""
    p = argparse.ArgumentParser()
    p.add_argument("root", help='a YCB root, or "proxy" for the stand-ins')
    p.add_argument("object_id")
    p.add_argument("--attempts", type=int, default=48)
    p.add_argument("--only", default="", help=only_help)
    p.add_argument("--override", action="append", default=[], help="collect config KEY=VALUE, as the check tool")
    return p


def check_backend(a: argparse.Namespace):
    """(backend, attempt chunk size, base seed, scale) of the check tool's attempts for parsed `a`."""
    attempt_cfg, chunk, seed = collection_attempt_config(a.override)
    source = "proxy" if a.root == "proxy" else "ycb_folder"
    backend = make_backend(dict(attempt_cfg, mesh_source=source, ycb_root=None if source == "proxy" else a.root))
    return backend, chunk, seed, get_spec(a.object_id).default_scale


def main(argv=None):
    p = check_attempts_parser("comma list of attempt indices to print in full")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    backend, chunk, seed, scale = check_backend(a)
    assert a.attempts <= chunk
    env = backend.env(a.object_id, scale, fresh=True)
    base = env.unwrapped
    rec: dict = {}
    orig_capture = base.tactile.capture

    def capture(forces, obj=None):
        out = orig_capture(forces, obj)
        if "close" not in rec:  # the first capture of an attempt is the rule's end-of-close one
            mesh = base.tactile._meshes[0]
            pose = base.obj.pose.to_transformation_matrix()[0].cpu().numpy()
            zs = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
            rec["close"] = dict(
                forces=np.round(torch.as_tensor(forces).reshape(-1).cpu().numpy(), 2).tolist(),
                imaged_forces=np.round(base.tactile.imaged_forces(base.obj).reshape(-1).cpu().numpy(), 2).tolist(),
                deformed_px=[int((out[s][keys.DEFORMATION] > 1e-4).sum()) for s in SIDES],
                max_def_mm=[round(float(out[s][keys.DEFORMATION].max()) * 1000, 3) for s in SIDES],
                obj_z_mm=[round(float(zs[:, 2].min()) * 1000, 1), round(float(zs[:, 2].max()) * 1000, 1)],
                pad_z_mm=[[round(float(z) * 1000, 1) for z in
                           (lk.pose.p[0, 2] - 0.5 * base.agent.PAD_HEIGHT, lk.pose.p[0, 2] + 0.5 * base.agent.PAD_HEIGHT)]
                          for lk in base.agent.pad_links],
                close_width_mm=round(float(base.gripper_width()[0]) * 1000, 1),
                contacts=contact_report(base),
                near=near_report(base),
                pad_tips_obj_frame_mm=pad_tips(base),
            )
        return out

    base.tactile.capture = capture
    orig_plan = backend.planner.plan

    def plan(*args):
        g = orig_plan(*args)
        op = base.obj.pose.to_transformation_matrix()[0].cpu().numpy()
        c = np.r_[g.center[0].cpu().numpy(), 1.0]
        rec["planned_obj_frame_mm"] = np.round((np.linalg.solve(op, c)[:3]) * 1000, 1).tolist()
        rec["planned"] = dict(xyz_mm=np.round(g.center[0].cpu().numpy() * 1000, 1).tolist(), yaw=round(float(g.yaw[0]), 3),
                              width_mm=round(float(g.width[0]) * 1000, 1), height_mm=round(float(g.height[0]) * 1000, 1))
        return g

    backend.planner.plan = plan
    only = {int(x) for x in a.only.split(",") if x}
    results = []
    counts: dict = {}
    for i in range(a.attempts):
        s = derive_seed(seed, "collect", a.object_id, scale, i)
        rec.clear()
        r = backend.episode_fn(env, [s], backend.planner, backend.perturbation)
        reason = r.reject_reason[0] or "kept"
        counts[reason] = counts.get(reason, 0) + 1
        g = r.sample[keys.GRASP][0]
        row = dict(i=i, seed=s, reason=reason, grasp_xyz_mm=np.round(g[:3] * 1000, 1).tolist(),
                   yaw=round(float(g[3]), 3), obj_pose=np.round(r.sample[keys.OBJECT_POSE][0], 4).tolist(), width_mm=round(float(g[4]) * 1000, 1), planned=rec.get("planned"), planned_obj=rec.get("planned_obj_frame_mm"), **rec.get("close", {}))
        results.append(row)
        summary = {k: row.get(k) for k in ("i", "seed", "reason", "grasp_xyz_mm", "forces", "imaged_forces",
                                           "deformed_px", "obj_z_mm")}
        links = {}
        for c in row.get("contacts", []):
            links[c["link"]] = round(links.get(c["link"], 0) + c["force_N"], 1)
        summary["link_forces"] = links
        print(json.dumps(summary), flush=True)
        if reason == keys.REJECT_NO_TACTILE or i in only:
            for c in row.get("contacts", []):
                print("   ", json.dumps(c), flush=True)
    print("counts", counts)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f)
    backend.close()


if __name__ == "__main__":
    sys.exit(main())
