"""``strata web MODEL.glb -o SITE`` and ``strata serve MODEL.glb``: the model in a browser (issue 14, docs/web.md).

``strata web`` writes a self-contained static site into the new (or empty) folder SITE: ``index.html``, the model,
the viewer's scripts and WebGL2 shaders, and three.js (nothing is fetched from the network at view time). Open
it through any HTTP server (browsers refuse module scripts from ``file://``). ``strata serve`` builds the same site
in a temporary folder and serves it on 127.0.0.1 (``--port``, default 8000; 0 picks a free one), printing the URL;
Ctrl-C stops it. The page takes ``?camera=`` (one cameras.json entry as URL-encoded JSON, the view ``strata render
--cameras`` draws) and ``?light=x,y,z`` (world direction, as ``strata render --light``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from strata.apps.web import build_site, three_folder
from strata.apps.web.server import make_server
from strata.cli.outputs import FOLDER, Output, add_overwrite_option, plan
from strata.core.errors import InputError
from strata.core.outputs import atomic_path
from strata.exchange.model_file import read_any_glb


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("web", help="write a self-contained web viewer site for a model",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("model", metavar="MODEL", type=Path, help="a Strata .glb model")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="SITE",
                        help="new (or empty) folder for the site")
    add_overwrite_option(parser)
    parser.set_defaults(func=run_web)
    serve = subparsers.add_parser("serve", help="serve a model's web viewer on 127.0.0.1 and print its URL",
                                  description=__doc__.splitlines()[0].replace("``", ""))
    serve.add_argument("model", metavar="MODEL", type=Path, help="a Strata .glb model")
    serve.add_argument("--port", type=int, default=8000, help="TCP port on 127.0.0.1 (default 8000; 0: any free one)")
    serve.set_defaults(func=run_serve)


def check_model(path: Path) -> None:
    """Refuse what the viewer cannot show, before anything is written: not a file, not a Strata .glb."""
    if not path.is_file():
        raise InputError(path, "file", "not found")
    if path.suffix.lower() != ".glb":
        raise InputError(path, "file", "expected a Strata .glb model")
    read_any_glb(path)  # a dynamic-textured, displaced or three-tier model, validated


def run_web(args: argparse.Namespace) -> int:
    plan(args, [Output(args.output, FOLDER)], [args.model])
    check_model(args.model)
    three = three_folder()
    with atomic_path(args.output) as tmp:
        tmp.mkdir()
        build_site(args.model, tmp, three)
    print(f"wrote the web viewer of {args.model} -> {args.output} (serve it over HTTP, e.g. strata serve "
          f"{args.model})")
    return 0


def run_serve(args: argparse.Namespace) -> int:
    if not 0 <= args.port <= 65535:
        raise InputError("--port", "port", f"expected 0..65535, got {args.port}")
    check_model(args.model)
    three = three_folder()
    with tempfile.TemporaryDirectory(prefix="strata-site-") as tmp:
        build_site(args.model, Path(tmp), three)
        try:
            server = make_server(Path(tmp), args.port)
        except OSError as exc:
            raise InputError("--port", "port", f"cannot listen on 127.0.0.1:{args.port}: {exc.strerror}") from None
        print(f"serving {args.model} at http://127.0.0.1:{server.server_address[1]}/ (Ctrl-C stops)", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            print("stopped", file=sys.stderr)
        finally:
            server.server_close()
    return 0
