"""The actor as ONNX, in the node pattern Isaac Lab exports (Sub/Div
normaliser, Gemm + Elu layers) with BeyondMimic's ``metadata_props``."""

from __future__ import annotations

import os
import tempfile

import numpy as np


def write_onnx(path, layers, mean, std, metadata: dict[str, str], producer="hitter_rs.train"):
    """Writes ``obs [1, n] -> actions [1, 29]``.

    ``layers``: ``[(W, b), ...]`` with ``W`` of shape ``(out, in)``; ELU between
    layers, none after the last. ``mean``/``std`` normalise the observation.
    The file is written to a temporary name and renamed into place.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    n_in = layers[0][0].shape[1]
    n_out = layers[-1][0].shape[0]
    inits = [numpy_helper.from_array(f32(mean), "obs_mean"), numpy_helper.from_array(f32(std), "obs_std")]
    nodes = [helper.make_node("Sub", ["obs", "obs_mean"], ["obs_c"]),
             helper.make_node("Div", ["obs_c", "obs_std"], ["obs_n"])]
    x = "obs_n"
    for k, (w, b) in enumerate(layers):
        inits += [numpy_helper.from_array(f32(w), f"w{k}"), numpy_helper.from_array(f32(b), f"b{k}")]
        nodes.append(helper.make_node("Gemm", [x, f"w{k}", f"b{k}"], [f"h{k}"], transB=1, name=f"gemm{k}"))
        x = f"h{k}"
        if k < len(layers) - 1:
            nodes.append(helper.make_node("Elu", [x], [f"a{k}"], alpha=1.0))
            x = f"a{k}"
    nodes.append(helper.make_node("Identity", [x], ["actions"]))
    graph = helper.make_graph(
        nodes, "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, n_in])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, n_out])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name=producer)
    model.ir_version = 8
    return _save(model, metadata, path)


def copy_with_metadata(source, path, metadata: dict[str, str]):
    """Writes ``source``'s network unchanged (its initialisers byte for byte)
    with ``metadata`` as its ``metadata_props``, through a temporary file."""
    import onnx

    model = onnx.load(os.fspath(source))
    del model.metadata_props[:]
    return _save(model, metadata, path)


def _save(model, metadata: dict[str, str], path):
    """``model`` with ``metadata`` added, checked, written through a temporary file."""
    import onnx

    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    onnx.checker.check_model(model)
    atomic_write(path, model.SerializeToString())
    return path


def atomic_write(path, data: bytes):
    """Writes ``data`` to a temporary file beside ``path`` and renames it into place."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is not what a user expects of an output
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_figure(fig, ax, ax2, title, path, legend="center right"):
    """One legend for both y axes, the title, and the figure as a PNG
    written to a temporary file renamed into place (the figure is closed)."""
    import io

    import matplotlib.pyplot as plt

    handles = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax2.legend(handles, [h.get_label() for h in handles], loc=legend, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
