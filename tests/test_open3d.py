"""mvdesc._open3d: Open3D imported with its browser viewer's Dash and Plotly deferred to first use.

Each check runs in a fresh interpreter: whether a module is imported is process state."""

from __future__ import annotations

from fresh import run_fresh


def test_viewer_packages_deferred_until_used():
    out = run_fresh("""
        import json, sys
        import numpy as np
        from mvdesc._open3d import open3d, point_cloud
        o3d = open3d()
        after_import = {m: m in sys.modules for m in ("dash", "plotly", "plotly.graph_objects")}
        finders = [type(f).__name__ for f in sys.meta_path]
        # Open3D's own viewer still works: the stand-ins import the real packages when used
        fig = o3d.visualization.get_plotly_fig([point_cloud(np.random.default_rng(0).random((50, 3)))])
        viewer = sys.modules["open3d.visualization.draw_plotly"]
        app = viewer.Dash("t")
        import dash
        import plotly.graph_objects as go
        print(json.dumps({"after_import": after_import, "finders": finders, "version": o3d.__version__,
                          "figure": type(fig).__module__ + "." + type(fig).__name__, "is_go": isinstance(fig, go.Figure),
                          "app": type(app) is dash.Dash, "div": viewer.html.Div is dash.html.Div,
                          "real": type(sys.modules["dash"]).__name__, "same": open3d() is o3d,
                          "quiet": o3d.utility.get_verbosity_level() == o3d.utility.VerbosityLevel.Error}))
    """)
    assert out["after_import"] == {"dash": False, "plotly": False, "plotly.graph_objects": False}
    assert "_ViewerFinder" not in out["finders"]
    assert out["version"] == "0.20.0"
    assert out["figure"].startswith("plotly.graph_objs") and out["is_go"]
    assert out["app"] and out["div"]
    assert out["real"] == "module"  # the real package, not a placeholder
    assert out["same"]
    assert out["quiet"]


def test_packages_imported_before_are_left_alone():
    out = run_fresh("""
        import json, sys
        import dash
        import open3d as pre  # a user who imported Open3D first: returned as it is, made quiet
        from mvdesc._open3d import open3d
        o3d = open3d()
        viewer = sys.modules["open3d.visualization.draw_plotly"]
        print(json.dumps({"same": o3d is pre, "real": viewer.Dash is dash.Dash,
                          "quiet": o3d.utility.get_verbosity_level() == o3d.utility.VerbosityLevel.Error}))
    """)
    assert out == {"same": True, "real": True, "quiet": True}
    out = run_fresh("""
        import json, sys
        import plotly  # the package, not yet its graph_objects
        from mvdesc._open3d import _Placeholder, open3d
        open3d()
        go = sys.modules["open3d.visualization.draw_plotly"].go
        print(json.dumps({"real_go": go is sys.modules.get("plotly.graph_objects") and not isinstance(go, _Placeholder),
                          "attribute": plotly.graph_objects is go, "dash": "dash" in sys.modules}))
    """)
    assert out == {"real_go": True, "attribute": True, "dash": False}


def test_concurrent_first_use_gives_one_module():
    out = run_fresh("""
        import json, sys, threading
        from mvdesc._open3d import open3d
        got = []
        threads = [threading.Thread(target=lambda: got.append(open3d())) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        print(json.dumps({"n": len(got), "one": len({id(m) for m in got}) == 1,
                          "complete": all(hasattr(m, "pipelines") for m in got), "dash": "dash" in sys.modules}))
    """)
    assert out == {"n": 4, "one": True, "complete": True, "dash": False}
