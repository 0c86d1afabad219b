//! The command line: `info` on the device, and the errors a user meets first.

use std::process::Command;

fn rope_gpu(envs: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rope-gpu"));
    cmd.arg("info");
    for (k, v) in envs {
        cmd.env(k, v);
    }
    cmd.output().expect("the binary runs")
}

#[test]
fn info_describes_the_adapter() {
    let out = rope_gpu(&[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for field in [
        "adapter:",
        "backend:",
        "driver:",
        "subgroups:",
        "storage binding",
    ] {
        assert!(stdout.contains(field), "missing {field} in:\n{stdout}");
    }
}

#[test]
fn no_vulkan_driver_is_a_clear_error_with_the_fix() {
    let out = rope_gpu(&[
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no usable GPU adapter")
            && stderr.contains("apt-get install mesa-vulkan-drivers"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn an_unknown_adapter_name_lists_the_adapters() {
    let out = rope_gpu(&[("ROPE_GPU_ADAPTER", "no-such-gpu-anywhere")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("ROPE_GPU_ADAPTER=no-such-gpu-anywhere matches none of"),
        "{stderr}"
    );
}
