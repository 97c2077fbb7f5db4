import json

from PIL import Image


def test_validate_bundled(run_cli):
    result = run_cli("validate", "levine-corner")
    assert result.code == 0, result.err
    assert "support3" in result.out and "expected link rate" in result.out


def test_validate_json_is_json(run_cli):
    result = run_cli("validate", "levine-corner", "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    assert info["mission"] == "levine-corner"
    assert [r["id"] for r in info["robots"]] == ["ap", "support1", "support2", "support3", "sensing"]
    mean = info["start_links"]["mean"]
    assert len(mean) == 5 and mean[0][0] == 0.0


def test_show_writes_png(run_cli, tmp_path):
    out = tmp_path / "m.png"
    result = run_cli("show", "levine-patrol", "-o", out)
    assert result.code == 0, result.err
    with Image.open(out) as img:
        assert img.size[0] > 400 and img.size[1] > 200
        assert len(img.getcolors(1 << 20) or []) > 10  # not a blank canvas


def test_schema_is_the_mission_schema(run_cli):
    result = run_cli("schema")
    schema = json.loads(result.out)
    assert set(schema["required"]) >= {"name", "map", "robots", "flows", "task"}
    assert schema["additionalProperties"] is False


def test_unknown_mission_name_suggests(run_cli):
    result = run_cli("validate", "levine-cornr")
    assert result.code == 2
    assert "did you mean 'levine-corner'" in result.err


def test_validate_shows_routes_without_circulations(run_cli):
    # the dense start formation: the raw SOCP optimum sends data support1 <-> support2
    # (tests/core/test_routing_circulation.py); the routes shown must not go round
    result = run_cli("validate", "levine-corner", "--json")
    assert result.code == 0, result.err
    for flow in json.loads(result.out)["start_routing"]["flows"]:
        links = {(r["from"], r["to"]) for r in flow["routes"]}
        assert links, flow
        assert not {(b, a) for a, b in links} & links, flow  # no two-way link
        order: list[str] = []  # and no longer cycle: the links admit a topological order
        pending = set(links)
        while pending:
            heads = {a for a, _ in pending} - {b for _, b in pending}
            assert heads, f"cycle among {pending}"
            order += sorted(heads)
            pending = {(a, b) for a, b in pending if a not in heads}
