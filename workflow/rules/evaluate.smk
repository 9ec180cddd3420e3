# Evaluation: per-view metrics (specdenoise metrics), the poster's two tables, error
# against run time, report figures. Each rule reads only what its numbers come from,
# so a new composition reruns compose, its metrics and what is built from them.


rule metrics_noisy:
    input:
        reference=reference(),
        halves=[reference(half="a"), reference(half="b")],
        noisy=get_ladder_renders,
    output:
        f"{EVAL_METRICS}/noisy.json",
    log:
        f"{LOGS}/metrics_noisy/{{scene}}/{{view}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        images=ladder_images,
        exposure=scene_exposure,
    shell:
        "specdenoise metrics --reference {input.reference} --halves {input.halves}"
        " --image {params.images} --exposure {params.exposure} --scene {wildcards.scene}"
        " --view {wildcards.view} --out {output} > {log} 2>&1"


rule metrics_denoised:
    input:
        unpack(get_denoised),
        reference=reference(),
        halves=[reference(half="a"), reference(half="b")],
    output:
        f"{EVAL_METRICS}/denoised.json",
    log:
        f"{LOGS}/metrics_denoised/{{scene}}/{{view}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        images=denoised_images,
        swaps=srd_models() + ["oidn"],
        exposure=scene_exposure,
        domain=config["denoise"]["compose_domain"],
    shell:
        "specdenoise metrics --reference {input.reference} --halves {input.halves}"
        " --image {params.images} --swap {params.swaps} --compose-domain {params.domain}"
        " --exposure {params.exposure} --scene {wildcards.scene} --view {wildcards.view}"
        " --out {output} > {log} 2>&1"


# The reference's own noise: one half against the other.
rule metrics_noise_floor:
    input:
        reference_a=reference(half="a"),
        reference_b=reference(half="b"),
    output:
        f"{EVAL_METRICS}/noise_floor.json",
    log:
        f"{LOGS}/metrics_noise_floor/{{scene}}/{{view}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        exposure=scene_exposure,
    shell:
        "specdenoise metrics --reference {input.reference_b} --image reference_halves={input.reference_a}"
        " --exposure {params.exposure} --scene {wildcards.scene} --view {wildcards.view}"
        " --out {output} > {log} 2>&1"


rule runtime:
    input:
        unpack(get_scene_metrics),
        benchmarks=get_runtime_benchmarks,
    output:
        csv=report(
            f"{TABLES}/runtime_{{scene}}.csv",
            caption="../report/runtime_table.rst",
            category="Error against run time",
            subcategory="{scene}",
            labels={"scene": "{scene}", "figure": "table"},
        ),
        md=f"{TABLES}/runtime_{{scene}}.md",
        png=report(
            f"{RESULTS}/plots/error_vs_time_{{scene}}.png",
            caption="../report/runtime_plot.rst",
            category="Error against run time",
            subcategory="{scene}",
            labels={"scene": "{scene}", "figure": "plot"},
        ),
        svg=f"{RESULTS}/plots/error_vs_time_{{scene}}.svg",
    log:
        f"{LOGS}/runtime/{{scene}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        plan=runtime_plan_json,
        metric=config["evaluate"]["runtime_metric"],
    shell:
        "specdenoise runtime --scene {wildcards.scene} --plan '{params.plan}'"
        " --metrics {input.metrics} --noise-floor {input.noise_floor} --metric {params.metric}"
        " --csv {output.csv} --md {output.md} --png {output.png} --svg {output.svg} > {log} 2>&1"


rule tables:
    input:
        unpack(get_all_metrics),
    output:
        table1_csv=report(
            f"{TABLES}/table1.csv",
            caption="../report/table1.rst",
            category="Tables",
            labels={"table": "1: luma/chroma swaps"},
        ),
        table1_md=f"{TABLES}/table1.md",
        table2_csv=report(
            f"{TABLES}/table2.csv",
            caption="../report/table2.rst",
            category="Tables",
            labels={"table": "2: methods"},
        ),
        table2_md=f"{TABLES}/table2.md",
        comparisons_csv=report(
            f"{TABLES}/comparisons.csv",
            caption="../report/comparisons.rst",
            category="Tables",
            labels={"table": "paired comparisons"},
        ),
        comparisons_md=f"{TABLES}/comparisons.md",
        summary=report(
            f"{RESULTS}/summary.md",
            caption="../report/summary.rst",
            category="Tables",
            labels={"table": "summary"},
        ),
    log:
        f"{LOGS}/tables.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        input_spp=config["render"]["input_spp"],
        bootstrap_seed=config["evaluate"]["bootstrap_seed"],
    shell:
        "specdenoise tables --metrics {input.metrics} --noise-floor {input.noise_floor}"
        " --runtime {input.runtime} --input-spp {params.input_spp}"
        " --bootstrap-seed {params.bootstrap_seed}"
        " --table1 {output.table1_csv} {output.table1_md}"
        " --table2 {output.table2_csv} {output.table2_md}"
        " --comparisons {output.comparisons_csv} {output.comparisons_md}"
        " --summary {output.summary} > {log} 2>&1"


rule figures:
    input:
        unpack(get_denoised),
        reference=reference(),
        noisy=noisy(spp=INPUT_SPP),
    output:
        report(
            f"{RESULTS}/figures/{{scene}}/{{view}}.png",
            caption="../report/figures.rst",
            category="Images",
            subcategory="{scene}",
            labels={"scene": "{scene}", "view": "{view}"},
        ),
    log:
        f"{LOGS}/figures/{{scene}}/{{view}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        exposure=scene_exposure,
    shell:
        "specdenoise figures --reference {input.reference} --image noisy={input.noisy}"
        " SRd={input.srd} OIDN={input.oidn} Final={input.final} --exposure {params.exposure}"
        " --title '{wildcards.scene} / {wildcards.view}' --out {output} > {log} 2>&1"


# train_srd writes loss.png as a plain output; the report shows this copy of it.
rule report_loss_curve:
    input:
        f"{SRD_MODEL}/loss.png",
    output:
        report(
            f"{RESULTS}/report/loss_{{model}}.png",
            caption="../report/loss_curve.rst",
            category="Training",
            labels={"model": "{model}"},
        ),
    log:
        f"{LOGS}/report_loss_curve/{{model}}.log",
    conda:
        "../../envs/evaluate.yaml"
    threads: 1
    resources:
        mem_mb=100,
        runtime=1,
    shell:
        "cp {input} {output} > {log} 2>&1"
