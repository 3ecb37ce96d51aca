"""The seed's figures: joint angles against references (Figures 29-31), and for line moves the
3-D path beside the straight line, x/y/z against time, the error 6.11 and the speed along the
path (Figures 32-35); optionally against a second run (HIL against simulation, Figure 45)."""
import numpy as np

from cosim.metrics import path_error


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def joint_step(result, path, title=None, signal="robot.qa", reference="planner.y", compare=None):
    """Joint angles (deg) against their references, one panel per joint."""
    plt = _pyplot()
    q, r = np.degrees(result[signal]), np.degrees(result[reference])
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7))
    for j, ax in enumerate(axes):
        ax.plot(result.time, r[:, j], "k--", lw=1, label=f"reference q{j + 1}")
        ax.plot(result.time, q[:, j], lw=1.6, label=f"q{j + 1}")
        if compare is not None:
            ax.plot(compare.time, np.degrees(compare[signal])[:, j], lw=1.2, alpha=0.8,
                    label=f"q{j + 1} ({compare.info.get('label', 'compare')})")
        ax.set_ylabel(f"joint {j + 1} [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "Joint angles")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def line_move(result, path, title=None, position="fk.p", reference="planner.p_ref", compare=None):
    """Four panels: 3-D path and line, x/y/z(t), error e(t) (6.11), speed along the path."""
    plt = _pyplot()
    t = result.time
    p, r = result[position] * 100.0, result[reference] * 100.0        # cm
    fig = plt.figure(figsize=(11, 8.5))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    ax3.plot(*p.T, lw=1.6, label="tool path")
    ax3.plot(*np.array([r[0], r[-1]]).T, "k--", lw=1, label="straight line A-B")
    if compare is not None:
        ax3.plot(*(compare[position] * 100.0).T, lw=1.2, label=compare.info.get("label", "compare"))
    ax3.set_xlabel("x [cm]")
    ax3.set_ylabel("y [cm]")
    ax3.set_zlabel("z [cm]")
    ax3.legend(fontsize="small")
    ax3.set_title("path (Fig. 32)")
    ax = fig.add_subplot(2, 2, 2)
    for j, name in enumerate("xyz"):
        line, = ax.plot(t, p[:, j], lw=1.6, label=name)
        ax.plot(t, r[:, j], "--", color=line.get_color(), lw=1)
        if compare is not None:
            ax.plot(compare.time, compare[position][:, j] * 100.0, ":", color=line.get_color(),
                    lw=1.4, label=f"{name} ({compare.info.get('label', 'compare')})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position [cm]")
    ax.set_title("coordinates (Fig. 33; dashed: reference)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    ax = fig.add_subplot(2, 2, 3)
    ax.plot(t, path_error(p, r) * 10.0, lw=1.4)
    if compare is not None:
        ax.plot(compare.time, path_error(compare[position], compare[reference]) * 1000.0, lw=1.2,
                label=compare.info.get("label", "compare"))
        ax.legend(fontsize="small")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error [mm]")
    ax.set_title("tool position error (6.11) (Fig. 34)")
    ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(2, 2, 4)
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1) if len(t) > 1 else np.zeros(len(t))
    ref_speed = np.linalg.norm(np.gradient(r, t, axis=0), axis=1) if len(t) > 1 else speed
    ax.plot(t, speed, lw=1.6, label="tool")
    ax.plot(t, ref_speed, "k--", lw=1, label="reference")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [cm/s]")
    ax.set_title("speed along the path (Fig. 35)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.suptitle(title or "Line move")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
