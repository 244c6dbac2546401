"""Engine commands: the model as MuJoCo MJCF, and its parameter vector with units."""
from __future__ import annotations

from .argtypes import number, path_arg

TITLE = "engine (gaitsim/core): the model itself"


def _mjcf(args) -> int:
    from .mjcf import to_mjcf
    from .model import load_model
    from .outputs import check_file_target, write_file_atomically

    if args.out:
        check_file_target(args.out)
    model = load_model(args.model)
    params = model.load_parameters(args.params) if args.params else model.default_parameters()
    text = to_mjcf(model, params)
    if args.out:
        write_file_atomically(args.out, text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def _parameters(args) -> int:
    from .model import load_model

    model = load_model(args.model)
    params = model.load_parameters(args.params) if args.params else model.default_parameters(args.mass, args.height)
    print(f"# {model.name} parameters: {params.source}")
    for name, unit, value in zip(params.names, params.units, params.values):
        print(f"{name:<22} {value:>12.6g}  {unit}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("mjcf", help="write the model as MuJoCo MJCF (same parameters)")
    p.add_argument("--model", default="gait2d")
    p.add_argument("--params", type=path_arg, help="parameter file (TOML)")
    p.add_argument("--out", type=path_arg, help="output file (default: stdout)")
    p.set_defaults(func=_mjcf)

    p = sub.add_parser("parameters", help="print a model's parameters with units")
    p.add_argument("--model", default="gait2d")
    p.add_argument("--params", type=path_arg, help="parameter file (TOML)")
    p.add_argument("--mass", type=number(10.0, 500.0), help="body mass, kg (10..500; default 75)")
    p.add_argument("--height", type=number(0.5, 3.0), help="height, m (0.5..3; default 1.8)")
    p.set_defaults(func=_parameters)
