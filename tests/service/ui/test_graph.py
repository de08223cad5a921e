"""The drawing's edge table reads as the list of edges it was made from."""

from __future__ import annotations

from service.ui import graph


def edges() -> list[graph.Edge]:
    return [
        graph.Edge(10 + i, f"a{i}", f"a{(i * 3) % 7}", "push", 0.1 * i, i, 2, 0.001 * i)
        for i in range(7)
    ]


def test_an_edge_table_indexes_slices_and_iterates_as_its_list() -> None:
    listed = edges()
    table = graph.EdgeTable.of(listed)
    assert len(table) == 7
    assert list(table) == listed
    assert table[3] == listed[3] and table[-1] == listed[-1]
    assert table[2:5] == listed[2:5] and table[5:100] == listed[5:] and table[::2] == listed[::2]


def test_a_table_and_its_list_draw_the_same_graph() -> None:
    nodes = [graph.Node(f"a{i}", 0.002, 0.01, None) for i in range(7)]
    from_list, from_table = (
        graph.draw(nodes, edges()),
        graph.draw(nodes, graph.EdgeTable.of(edges())),
    )
    assert from_list == from_table
    assert from_list.edges.count('class="edge"') == 7  # the a0 -> a0 loop too
