"""The README's stage table matches the code: rule files, rules, subcommands, modules."""

import re
from pathlib import Path

from specdenoise.__main__ import STAGES

REPO = Path(__file__).resolve().parents[2]
RULES = REPO / "workflow" / "rules"


def stage_rows() -> list[list[str]]:
    lines = (REPO / "README.md").read_text().splitlines()
    start = lines.index("| stage | rule file | rules | subcommand | module |")
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def names(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", cell)


def defined_rules(smk: Path) -> set[str]:
    text = smk.read_text()
    return set(re.findall(r"^rule (\w+):", text, re.MULTILINE)) | set(
        re.findall(r"^use rule \w+ as (\w+)", text, re.MULTILINE)
    )


def test_every_row_names_what_exists():
    rows = stage_rows()
    assert len(rows) >= 10
    for stage, rule_file, rules, subcommand, module in rows:
        (smk,) = names(rule_file)
        assert set(names(rules)) <= defined_rules(RULES / smk), (stage, smk)
        if subcommand == "–":
            continue
        (command,), (module_file,) = names(subcommand), names(module)
        assert (REPO / "src" / "specdenoise" / module_file).is_file(), module_file
        assert STAGES[command] == f"specdenoise.{Path(module_file).stem}", command
        text = (RULES / smk).read_text()
        for rule in names(rules):  # a rule of its own (not a `use rule`) runs the subcommand
            if f"\nrule {rule}:" in f"\n{text}":
                body = re.split(r"\n(?:use )?rule ", text.split(f"rule {rule}:", 1)[1])[0]
                assert f"specdenoise {command} " in body, rule


def test_every_rule_and_subcommand_is_in_the_table():
    rows = stage_rows()
    listed_rules = {r for row in rows for r in names(row[2])}
    all_rules = set().union(*(defined_rules(f) for f in RULES.glob("*.smk")))
    assert listed_rules == all_rules
    assert {c for row in rows for c in names(row[3])} == set(STAGES)
