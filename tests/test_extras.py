"""Optional parts import their extra's packages only when used, and name the extra when missing."""
import subprocess
import sys

import pytest

from vltsafe_bench.specifiers import vlm


def test_the_vlm_backend_module_imports_neither_openai_nor_pydantic():
    code = ("import sys, vltsafe_bench.specifiers.vlm, vltsafe_bench.specifiers.commands; "
            "print(sorted(m for m in ('openai', 'pydantic') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize("missing", ["pydantic", "openai"])
def test_a_missing_vlm_package_names_the_extra_that_installs_it(missing, monkeypatch):
    monkeypatch.setitem(sys.modules, missing, None)  # import of a None entry raises ImportError
    specifier = vlm.VLMSpecifier(base_url="http://127.0.0.1:9/v1")
    use = (lambda: vlm.response_schema(("mug",))) if missing == "pydantic" else specifier._get_client
    with pytest.raises(ImportError, match=rf"needs the '{missing}' package.*pip install 'vltsafe-bench\[vlm\]'"):
        use()
