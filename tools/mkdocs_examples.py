"""A mkdocs hook (``hooks:`` in mkdocs.yml): the notebooks of ``examples/`` become pages of the
site, read from ``examples/`` itself, so that folder stays their one copy (docs/ holds none, and
no link is needed, which a Windows checkout or an archive might not keep).

``examples/NAME.ipynb`` is the source file ``examples/NAME.ipynb`` of the site (the nav names it
so), rendered to ``examples/NAME/`` by the mkdocs-jupyter plugin, which executes it during the
build. The files are added before the plugins see the list (mkdocs-jupyter takes its notebooks
there), and ``mkdocs serve`` watches the folder.
"""
import pathlib

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@event_priority(100)  # first: before mkdocs-jupyter's on_files turns the notebooks into pages
def on_files(files, config, **kwargs):
    for path in sorted(EXAMPLES.glob("*.ipynb")):
        files.append(File(path.relative_to(ROOT).as_posix(), src_dir=str(ROOT), dest_dir=config["site_dir"],
                          use_directory_urls=config["use_directory_urls"]))
    return files


def on_serve(server, config, builder, **kwargs):
    server.watch(str(EXAMPLES))
    return server
