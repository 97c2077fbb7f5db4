"""YAML parsing for files from other people: ``yaml.safe_load`` with three more refusals.

* a key given twice in one mapping (``safe_load`` silently keeps the last one);
* nesting deeper than :data:`MAX_DEPTH` (which would otherwise exhaust the stack);
* anchors and aliases that expand to more than :data:`MAX_NODES` nodes, or refer to
  themselves (a few lines of aliases can stand for billions of values).

Parsing only: the loader reads the bytes.
"""

from __future__ import annotations

from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, SequenceNode

MAX_DEPTH = 64
MAX_NODES = 200_000


class StrictYamlError(yaml.YAMLError):
    """A refused document, with the position of the problem when known."""

    def __init__(self, problem: str, mark: Any = None) -> None:
        super().__init__(problem)
        self.problem = problem
        self.problem_mark = mark


class _StrictLoader(yaml.SafeLoader):
    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
                raise StrictYamlError(f"nested deeper than {MAX_DEPTH} levels", mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable: safe_load reports it below
            if first is not None:
                raise StrictYamlError(
                    f"duplicate key {key!r} (first at line {first.line + 1})", key_node.start_mark
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep)


def _expanded_size(root: Node) -> int:
    """Nodes in the document with every alias expanded (refusing recursive anchors)."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: Node) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise StrictYamlError("an anchor refers to itself (recursive alias)", node.start_mark)
        active.add(key)
        total = 1
        if isinstance(node, MappingNode):
            total += sum(size(k) + size(v) for k, v in node.value)
        elif isinstance(node, SequenceNode):
            total += sum(size(v) for v in node.value)
        active.discard(key)
        sizes[key] = min(total, MAX_NODES + 1)
        return sizes[key]

    return size(root)


def parse_yaml(text: str) -> Any:
    """Parse one YAML document like ``yaml.safe_load``, with the refusals above.

    Raises:
        yaml.YAMLError: invalid YAML, or one of the refusals (a :class:`StrictYamlError`).
    """
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node) > MAX_NODES:
            raise StrictYamlError(f"more than {MAX_NODES} values once anchors and aliases are expanded")
        return loader.construct_document(node)
    finally:
        loader.dispose()
