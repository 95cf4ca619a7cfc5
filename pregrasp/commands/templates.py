"""`pregrasp templates list | show NAME | validate FILE | train-classifier`: the template database."""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from pregrasp.commands import CommandResult
from pregrasp.errors import OutputPathError, TemplateError

VARIANTS = ("categories", "single_class", "misclassified")  # pregrasp.knowledge.schema.VARIANTS


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("templates", help="the template database: list, show, validate, train the classifier")
    sub = parser.add_subparsers(dest="templates_command", metavar="ACTION")
    sub.required = True

    def common(p: argparse.ArgumentParser, database: bool = True) -> None:
        p.add_argument("--json", action="store_true", default=argparse.SUPPRESS, help="print one JSON object on stdout")
        if database:
            p.add_argument("--file", metavar="TOML", help="a template database (default: the shipped one)")

    p = sub.add_parser("list", help="categories, preshapes, grasp types, manipulations and regions")
    common(p)
    p.add_argument("--variant", choices=VARIANTS, default="categories", help="database variant (paper §7)")
    p = sub.add_parser("show", help="one entry (category, preshape, grasp type, manipulation or region)")
    p.add_argument("name", metavar="NAME")
    common(p)
    p.add_argument("--variant", choices=VARIANTS, default="categories", help="database variant (paper §7)")
    p = sub.add_parser("validate", help="check a template database file; lists every fault")
    p.add_argument("path", metavar="FILE")
    common(p, database=False)
    p = sub.add_parser("train-classifier", help="retrain the category classifier from the examples (deterministic)")
    common(p)
    p.add_argument("--out", metavar="FILE", help="write the model here (default: the package's classifier.json)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampling and the network (default 0)")
    return parser


def run(args: argparse.Namespace) -> CommandResult:
    from pregrasp.knowledge.loader import load_database
    from pregrasp.knowledge.render import entry_payload, entry_text, list_payload, list_text

    action = args.templates_command
    if action == "list":
        db = load_database(args.file, variant=args.variant)
        return CommandResult(payload=list_payload(db), text=list_text(db))
    if action == "show":
        db = load_database(args.file, variant=args.variant)
        try:
            payload = entry_payload(db, args.name)
        except KeyError:
            known = [n for names in db.names().values() for n in names]
            raise TemplateError(f"{db.source}: no entry named {args.name!r} (try `pregrasp templates list`; "
                                f"e.g. {', '.join(known[:4])})") from None
        return CommandResult(payload=payload, text=entry_text(payload))
    if action == "validate":
        return _validate(args.path)
    return _train(args)


def _validate(path: str) -> CommandResult:
    from pregrasp.knowledge.loader import load_database

    try:
        db = load_database(path)
    except TemplateError as error:
        problems = list(error.problems)
        text = "\n".join(problems + [f"{Path(path).name}: invalid ({len(problems)} problem{'s' * (len(problems) != 1)})"])
        return CommandResult(payload={"file": str(path), "valid": False, "problems": problems, "exit_code": 2},
                             text=text, exit_code=2)
    counts = {k: len(v) for k, v in db.names().items()}
    summary = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in counts.items())
    return CommandResult(payload={"file": str(path), "valid": True, "problems": [], "counts": counts},
                         text=f"{Path(path).name}: valid ({summary})")


def _output_path(out: str | None, force: bool) -> Path:
    from pregrasp.classify.model import default_model_path

    default = default_model_path()
    if out is None:
        return default
    target = Path(out)
    if not target.parent.is_dir():
        raise OutputPathError(f"--out {out}: folder {target.parent} does not exist")
    if target.is_dir():
        raise OutputPathError(f"--out {out} is a folder; give a file name such as classifier.json")
    if target.exists() and not force and target.resolve() != default.resolve():
        raise OutputPathError(f"--out {out} exists; add --force to overwrite it")
    return target


def _train(args: argparse.Namespace) -> CommandResult:
    from pregrasp.classify.library import training_examples
    from pregrasp.classify.model import dumps
    from pregrasp.classify.training import TrainingConfig, train_classifier
    from pregrasp.knowledge.loader import load_database

    target = _output_path(args.out, args.force)
    db = load_database(args.file)
    pairs = [(name, c.name) for c in db.categories.values() for name in c.examples]
    examples = training_examples(pairs)
    weights = train_classifier(examples, tuple(db.categories), TrainingConfig(seed=args.seed))
    text = dumps(weights)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".classifier-", suffix=".json")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, target)
    except OSError as error:
        Path(tmp).unlink(missing_ok=True)
        raise OutputPathError(f"cannot write {target}: {error.strerror}") from None
    record = weights.training
    lines = [f"trained on {len(examples)} examples ({db.source}), seed {args.seed}: "
             f"{record['points']} samples, agreement with the noise model {record['agreement_with_noise_model']:.3f}"]
    for e in examples:
        f = e.features
        lines.append(f"  {e.category:<10} {e.name:<16} {f.length:.4f} x {f.width:.4f} x {f.height:.4f} m, "
                     f"{f.mass:.3f} kg, curvature {f.curvature:.3f}")
    lines.append(f"wrote {target}")
    payload = {"path": str(target), "seed": args.seed, "examples": [
        {"name": e.name, "category": e.category, "features": e.features.as_dict()} for e in examples],
        "samples": record["points"], "agreement_with_noise_model": record["agreement_with_noise_model"]}
    return CommandResult(payload=payload, text="\n".join(lines))



