"""
The demo's report, written as files.

Tile tables like the paper's Fig. 8, exploration traces like its Figs. 3 and 4, the table
of how touched units moved, and summary.json. Figures use matplotlib's object API, no
pyplot and no display.
"""

import glob
import json
import os

from matplotlib.figure import Figure
import numpy as np
from skin_reflex.core.weights import DEFAULT_BANDWIDTH_FACTOR, lowpass


def tile_pictures(smmap, out_dir):
    """Write one picture per tile (units x DoFs, signed weights); return the paths."""
    paths = []
    for index, tile in enumerate(smmap.tiles):
        fig = Figure(figsize=(6.5, 7))
        ax = fig.subplots()
        image = ax.imshow(tile.lateral, cmap='RdBu_r', vmin=-1, vmax=1, aspect='auto')
        for (row, col), w in np.ndenumerate(tile.lateral):
            ax.text(col, row, f'{w:+.2f}', ha='center', va='center', fontsize=7)
        ax.set_xticks(range(len(tile.dof_names)), [f'DoF {d + 1}'
                                                   for d in range(len(tile.dof_names))])
        ax.set_yticks(range(len(tile.su_ids)), [f'SU {u}' for u in tile.su_ids])
        pose = ', '.join(f'{q:+.2f}' for q in tile.pose)
        ax.set_title(f'tile {index}: lateral weights\npose [{pose}] rad', fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.6, label='lateral weight w')
        fig.tight_layout()
        path = os.path.join(out_dir, f'tile_{index}.png')
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def exploration_traces(trace_dir, out_dir, unit=8, dof=1):
    """Write Fig. 3- and Fig. 4-like pictures of each exploration record; return the paths."""
    paths = []
    for n, path in enumerate(sorted(glob.glob(os.path.join(trace_dir, '*.npz')))):
        data = np.load(path)
        su_ids = data['su_ids'].tolist()
        row = su_ids.index(unit) if unit in su_ids else 0
        joints = data['joints'].tolist()
        fig = Figure(figsize=(10, 7))
        axes = fig.subplots(3, 1, sharex=True)
        offset = 0.0
        for d in range(len(joints)):
            command, q, accel = data[f'command_{d}'], data[f'q_{d}'], data[f'accel_{d}']
            t0 = command[0, 0]
            axes[0].plot(command[:, 0] - t0 + offset, command[:, 1], label=f'DoF {d + 1}')
            axes[1].plot(q[:, 0] - t0 + offset, q[:, 1:] - q[0, 1:])
            t = offset + np.arange(len(accel)) * 0.001
            for axis, colour in zip(range(3), 'rgb'):
                axes[2].plot(t, accel[:, row, axis], colour, linewidth=0.5,
                             label='xyz'[axis] if d == 0 else None)
            offset = t[-1] + 0.1
        axes[0].set_ylabel('commanded\nvelocity, rad/s')
        axes[0].legend(fontsize=7, ncol=len(joints))
        axes[1].set_ylabel('joint position\nchange, rad')
        axes[2].set_ylabel(f'SU {su_ids[row]} accel,\nm/s^2 (raw)')
        axes[2].legend(fontsize=7)
        axes[2].set_xlabel('time, s (records back to back)')
        fig.suptitle("exploration: one DoF after the other (like the paper's Fig. 3)")
        fig.tight_layout()
        fig3 = os.path.join(out_dir, f'exploration_{n}_fig3.png')
        fig.savefig(fig3, dpi=100)
        paths.append(fig3)

        accel = data[f'accel_{min(dof, len(joints) - 1)}'][:, row, :]
        filtered = lowpass(accel - accel.mean(axis=0), 1000.0, DEFAULT_BANDWIDTH_FACTOR * 2.0)
        t = np.arange(len(accel)) * 0.001
        fig = Figure(figsize=(9, 4))
        ax = fig.subplots()
        for axis, colour in zip(range(3), 'rgb'):
            ax.plot(t, accel[:, axis] - accel[:, axis].mean(), colour, alpha=0.3,
                    linewidth=0.5)
            ax.plot(t, filtered[:, axis], colour, label=f'{"xyz"[axis]} filtered')
        z = filtered[:, 2]
        for level, name in ((0.5 * z.min(), 'n_min,z,1/2'), (0.5 * z.max(), 'n_max,z,1/2')):
            hit = np.argmax(z <= level) if level < 0 else np.argmax(z >= level)
            ax.axvline(t[hit], color='k', linestyle=':')
            ax.text(t[hit], level, name, fontsize=8)
        ax.set_xlabel('time, s')
        ax.set_ylabel('m/s^2, mean removed')
        ax.set_title(f'SU {su_ids[row]}, DoF {dof + 1}: weight extraction (like Fig. 4)')
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig4 = os.path.join(out_dir, f'exploration_{n}_fig4.png')
        fig.savefig(fig4, dpi=100)
        paths.append(fig4)
    return paths


def touch_table(results, out_dir):
    """Write touch_table.md: how each measured unit moved along its normal."""
    lines = ['| reaction | scenario | touched units | measured unit | displacement along its '
             'normal, mm | direction | fastest joint velocity commanded, rad/s |',
             '|---|---|---|---|---|---|---|']
    for r in results:
        lines.append(f'| {r.get("reaction", "lateral_eq8")} | {r["name"]} | {r["touched"]} | '
                     f'{r["measured"]} | {r["displacement_mm"]:+.1f} | {r["direction"]} | '
                     f'{r["fastest_command_rad_s"]:.3f} |')
    path = os.path.join(out_dir, 'touch_table.md')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('\n'.join(lines) + '\n\nNegative: away from the hand (the hand is on the '
                     "unit's +z side); positive: toward it.\n")
    return path


def accuracy_table(results, out_dir):
    """Write accuracy.md: each tile by each method against the URDF (map compare's table)."""
    from skin_reflex.sim.map_compare import table
    path = os.path.join(out_dir, 'accuracy.md')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('Each tile against the kinematics of the URDF (`python -m skin_reflex map '
                     'compare`): the stored lateral weights (paper_eq6) and those of the '
                     "tile's stored Jacobians (regression), from the same exploration.\n\n"
                     '```\n' + table(results) + '\n```\n')
    return path


def write_summary(summary, out_dir):
    """Write summary.json; return its path."""
    path = os.path.join(out_dir, 'summary.json')
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(summary, stream, indent=2)
    return path
