"""The `ctr reproduce` assembler: parts joined into report.md and tables.json, missing parts
noted."""
import json
import math
import sys
import types

from ctr_tools.reproduce import report
from ctr_tools.reproduce.common import Prose, Section


def test_assembler_writes_report_and_tables_and_skips_missing_parts(tmp_path, monkeypatch):
    chapter = types.ModuleType("ctr_fake_chapter")

    def run(out_dir, grid, progress=True):
        (out_dir / "fake.png").write_bytes(b"png")
        tables = {"values": [1.0, math.nan], "nested": {"inf": math.inf}}
        return Section("## Fake part\n\n| a | b |\n|---|---|\n| 1 | 2 |\n", tables,
                       Prose(tables))

    chapter.run = run
    monkeypatch.setitem(sys.modules, "ctr_fake_chapter", chapter)
    monkeypatch.setattr(report, "PARTS", {
        "fake": report.Part("Fake part", ("ctr_fake_chapter",), "json"),
        "absent": report.Part("Absent part", ("ctr_fake_chapter",), "ctr_absent_library")})
    result = report.assemble(tmp_path / "out", parts=("fake", "absent"), progress=False)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## Fake part" in text and "| 1 | 2 |" in text
    assert "Absent part" in text and "skipped" in text
    assert result["skipped"] == ["Absent part: `ctr_absent_library` is not available; "
                                 "this part was skipped."]
    tables = json.loads((tmp_path / "out" / "tables.json").read_text())
    assert tables == {"fake": {"values": [1.0, None], "nested": {"inf": None}}}
    assert (tmp_path / "out" / "fake.png").exists()
