"""kernels.numba_runtime: numba is readied without importing scipy.linalg (its BLAS probe),
scipy.linalg stays importable, and a numba that needs scipy.linalg is imported as usual."""
import subprocess
import sys
import textwrap


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], check=True,
                         capture_output=True, text=True)
    return out.stdout.strip()


def test_ready_without_the_blas_probe_and_scipy_linalg_importable_after():
    got = _run("""
        import sys
        from vlrc_eval.kernels.numba_runtime import load_numba
        numba = load_numba()
        from numba.np import arraymath
        print("scipy.linalg" in sys.modules, arraymath._HAVE_BLAS, load_numba() is numba)
        import scipy.linalg
        print(scipy.linalg.norm([3.0, 4.0]))
    """)
    assert got.splitlines() == ["False False True", "5.0"]


def test_scipy_linalg_loaded_first_is_left_alone():
    got = _run("""
        import scipy.linalg
        from vlrc_eval.kernels.numba_runtime import load_numba
        load_numba()
        from numba.np import arraymath
        print(arraymath._HAVE_BLAS)
    """)
    assert got == "True"


def test_a_numba_that_needs_scipy_linalg_is_imported_the_ordinary_way():
    got = _run("""
        import sys
        from vlrc_eval.kernels import numba_runtime
        def needs_it():
            import scipy.linalg  # raises ImportError while hidden
        numba_runtime._ready_cpu_target = needs_it
        numba = numba_runtime.load_numba()
        print(numba.__name__, sys.modules.get("scipy.linalg", 0) is not None)
        import scipy.linalg
        print(scipy.linalg.norm([6.0, 8.0]))
    """)
    assert got.splitlines() == ["numba True", "10.0"]


def test_run_on_threads_puts_the_count_back():
    from vlrc_eval.kernels.numba_runtime import load_numba, run_on_threads

    numba = load_numba()
    before = numba.get_num_threads()
    seen = []
    run_on_threads(1, lambda: seen.append(numba.get_num_threads()), ())
    run_on_threads(10 ** 6, lambda: seen.append(numba.get_num_threads()), ())  # capped
    assert seen == [1, numba.config.NUMBA_NUM_THREADS]
    assert numba.get_num_threads() == before
