"""Replaces the text between <!-- NAME:begin --> and <!-- NAME:end --> in a Markdown file."""
import sys


def replace_section(path, name, text):
    doc = open(path).read()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if begin not in doc or end not in doc:
        sys.exit(f"{path} lacks the {begin} / {end} markers")
    head, rest = doc.split(begin, 1)
    _, tail = rest.split(end, 1)
    open(path, "w").write(head + begin + "\n" + text + end + tail)
