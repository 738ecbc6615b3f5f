"""Measured numbers reach docs/ through the command that measured them: one section each."""

from ocmpc_core.machine_info import cpu_name, machine
from ocmpc_evaluation.measurement_doc import MeasurementLog, write_section


def test_a_section_is_replaced_in_place_and_the_rest_of_the_page_kept(tmp_path):
    page = tmp_path / "speed.md"
    page.write_text(
        "# Title\n\nintro\n\n<!-- a -->\nold a\n<!-- /a -->\n\n<!-- b -->\nold b\n<!-- /b -->\n"
    )
    write_section(page, "a", "new a\nline 2")
    text = page.read_text()
    assert (
        "old a" not in text
        and "new a\nline 2" in text
        and "old b" in text
        and text.startswith("# Title")
    )
    write_section(page, "c", "c body")
    assert page.read_text().rstrip().endswith("<!-- c -->\nc body\n<!-- /c -->")
    write_section(page, "a", "third")
    assert page.read_text().count("<!-- a -->") == 1 and "new a" not in page.read_text()


def test_the_log_prints_and_writes_the_command_and_its_lines(tmp_path, capsys):
    log = MeasurementLog("bench_x", "X speed", ["--repeats", "3"])
    log.print("  thing 12.5 ms")
    log.write(tmp_path / "speed.md")
    log.write(None)  # no --doc: nothing written
    text = (tmp_path / "speed.md").read_text()
    assert "`ros2 run ocmpc_evaluation bench_x --repeats 3`" in text and "  thing 12.5 ms" in text
    assert "CPU cores" in text and "### X speed" in text
    assert "thing 12.5 ms" in capsys.readouterr().out


def test_results_report_writes_a_runs_table_as_a_section(tmp_path):
    import json

    from ocmpc_evaluation.results_report import main

    row = {
        "scenario": "one_object",
        "method": "ocmpc",
        "episodes": 2,
        "success_rate_2cm": 0.5,
        "success_rate_5cm": 1.0,
        "mean_initial_distance_m": 0.225,
        "mean_final_distance_m": 0.03,
        "pushes_mean": 20.0,
        "plan_ms_median": 12.0,
    }
    config = {
        "command": "benchmark --camera kinect2_qhd",
        "camera": "kinect2_qhd",
        "noise": "kinect2",
        "episodes": 2,
        "seed": 1000,
        "cpu_count": 2,
        "wall_time_s": 60.0,
    }
    run = tmp_path / "run.json"
    run.write_text(json.dumps({"config": config, "rows": [row]}))
    page = tmp_path / "page.md"
    main(["--json", str(run), "--section", "qhd=Kinect qhd", "--doc", str(page)])
    text = page.read_text()
    assert "### Kinect qhd" in text and "| one_object | ocmpc | 2 | 50 % | 100 % |" in text
    assert "ros2 run ocmpc_evaluation benchmark --camera kinect2_qhd" in text


def test_the_machine_line_names_the_cpu_and_its_widest_vector_isa():
    xeon = ("processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) Processor\n"
            "flags\t\t: fpu sse2 avx avx2 fma avx512f avx512bw amx_tile amx_bf16\n\n"
            "processor\t: 1\nmodel name\t: other\n")
    epyc = "model name\t: AMD EPYC 9B14\nflags\t\t: sse2 avx avx2 fma\n"
    assert cpu_name(xeon) == "Intel(R) Xeon(R) Processor, AVX-512 + AMX"
    assert cpu_name(epyc) == "AMD EPYC 9B14, AVX2"
    assert cpu_name("model name\t: Old One\nflags\t: sse2\n") == "Old One"
    assert cpu_name() in machine()
