"""The package's import graph reads top to bottom: a room imports only the rooms below it.

A room is a package folder of ``rmpc_jax/`` or a module at its root. :data:`LAYERS` lists them
from the top (the analysis of finished studies) to the bottom (plain constants); every import
(lazy ones inside functions included) goes from a room to a room of a lower layer, never up
and never sideways within a layer. A new room must be placed in :data:`LAYERS`. No JAX.
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1] / "rmpc_jax"
LAYERS = (
    ("analysis", "bench"),  # comparing finished studies; timing and profiling
    ("study",),  # running and storing studies
    ("loop",),  # closed-loop episodes
    ("perception", "planners"),  # Real-to-Sim; the planners
    ("physics", "variants", "reference", "sharding"),  # the look-ahead and its engines; the oracle
    ("rmp",),  # the field
    ("reeds_shepp", "scene"),  # car paths; host-side scene setup
    ("robots",),
    ("library", "metrics", "mjx_import", "vec"),  # foundations
    ("constants",),
)
RANK = {room: i for i, rooms in enumerate(LAYERS) for room in rooms}


def room_of(module: str) -> str | None:
    """The room of a dotted module name inside ``rmpc_jax`` (None outside it or for the package)."""
    parts = module.split(".")
    return parts[1] if parts[0] == "rmpc_jax" and len(parts) > 1 else None


def imports(path: pathlib.Path):
    """``(line, module)`` of every import in a file, absolute (the package uses no relative ones)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}:{node.lineno}: a relative import"
            if node.module == "rmpc_jax":  # from rmpc_jax import rmp, variants
                yield from ((node.lineno, f"rmpc_jax.{a.name}") for a in node.names)
            else:
                yield node.lineno, node.module


def files():
    return sorted(ROOT.rglob("*.py"))


def test_every_room_has_a_layer():
    rooms = {p.stem if p.parent == ROOT else p.relative_to(ROOT).parts[0] for p in files()}
    rooms.discard("__init__")
    assert rooms == set(RANK), (sorted(rooms - set(RANK)), sorted(set(RANK) - rooms))


def test_no_import_goes_up_or_sideways():
    bad = []
    for path in files():
        src = path.stem if path.parent == ROOT else path.relative_to(ROOT).parts[0]
        if src == "__init__":
            continue
        for line, module in imports(path):
            dst = room_of(module)
            if dst is not None and dst != src and RANK[dst] <= RANK[src]:
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {src} imports {module}")
    assert not bad, "\n".join(bad)
