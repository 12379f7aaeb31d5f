"""Read a Rerun recording (.rrd) back with Rerun's own reader (the rerun-sdk package) and print
a JSON summary of it: its SDK version, every entity and its row count, the capture index of
each depth image and segmentation, the point count of each capture's cloud, the particle
counts of each particle-filter step, and the text of every event."""

import json
import sys

import rerun as rr
from rerun.experimental import RrdReader


def rows(chunk, component):
    """(capture index or None, value) for each row of `chunk` holding `component`."""
    rb = chunk.to_record_batch()
    if component not in rb.schema.names:
        return []
    values = rb.column(component).to_pylist()
    captures = (
        rb.column("capture").to_pylist() if "capture" in rb.schema.names else [None] * len(values)
    )
    return [(c, v) for c, v in zip(captures, values) if v is not None]


def summary(path):
    out = {
        "version": rr.__version__,
        "entities": {},
        "depth_captures": [],
        "segmentation_captures": [],
        "cloud_points": {},
        "particles_before": [],
        "particles_after": [],
        "events": [],
    }
    for chunk in RrdReader(path).stream():
        e = chunk.entity_path
        out["entities"][e] = out["entities"].get(e, 0) + chunk.num_rows
        if e == "/world/camera/depth":
            out["depth_captures"] += [c for c, _ in rows(chunk, "DepthImage:buffer")]
        elif e == "/world/camera/segmentation":
            out["segmentation_captures"] += [c for c, _ in rows(chunk, "SegmentationImage:buffer")]
        elif e == "/world/captures/cloud":
            for c, v in rows(chunk, "Points3D:positions"):
                out["cloud_points"][str(c)] = len(v)
        elif e.startswith("/world/pf/particles/"):
            key = "particles_" + e.rsplit("/", 1)[1]
            out[key] += [len(v) for _, v in rows(chunk, "Points3D:positions")]
        elif e == "/events":
            out["events"] += [t for _, v in rows(chunk, "TextLog:text") for t in v]
    out["depth_captures"].sort()
    out["segmentation_captures"].sort()
    return out


if __name__ == "__main__":
    print(json.dumps(summary(sys.argv[1])))
