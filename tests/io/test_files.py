"""check_input_file: only regular files are read (issue 29)."""
import os, pytest
from hybridocc.errors import InputFileError
from hybridocc.io import check_input_file
def test_only_regular_files_pass(tmp_path):
    f = tmp_path / "a.txt"; f.write_text("x")
    assert check_input_file(f) == str(f)
    os.symlink(f, tmp_path / "link"); assert check_input_file(tmp_path / "link")
    os.mkfifo(tmp_path / "fifo")
    for p, m in [(tmp_path / "fifo", "is not a regular file \\(a FIFO\\)"), (tmp_path, "is a directory"),
                 ("/dev/zero", "character device"), (tmp_path / "none", "no such file")]:
        with pytest.raises(InputFileError, match=m): check_input_file(p, "scene")
    os.symlink(tmp_path / "loop", tmp_path / "loop")
    with pytest.raises(InputFileError, match="cannot be read"): check_input_file(tmp_path / "loop")
