"""A user's own test-matrix file, as the tests write one: the built-in file cut down as a
user would edit a copy (``evaluate``, ``compare`` and ``optimize --matrix`` read it)."""


def user_matrix(folder, speeds="[9.3]", locations=("C", "F"), edit=lambda text: text, name="matrix.toml"):
    """The built-in matrix file with ``speeds`` and the ``[[location]]`` blocks of
    ``locations`` only, then ``edit`` applied to the text, written to ``folder/name``."""
    from helmetopt.data_files import builtin_text

    head, *blocks = builtin_text("nfl_test_matrix.toml").split("[[location]]\n")
    head = head.replace("speeds_m_s = [5.5, 7.4, 9.3]", f"speeds_m_s = {speeds}")
    kept = [block for block in blocks if block.startswith(tuple(f'name = "{name}"\n' for name in locations))]
    path = folder / name
    path.write_text(edit(head + "".join(f"[[location]]\n{block}" for block in kept)))
    return path
