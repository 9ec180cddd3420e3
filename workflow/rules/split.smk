# Train/test split by viewpoint.


rule split:
    output:
        f"{RESULTS}/split.json",
    log:
        f"{LOGS}/split.log",
    conda:
        "../../envs/render.yaml"
    params:
        views=split_view_counts_json(),
        test_fraction=config["split"]["test_fraction"],
        seed=config["seed"],
    shell:
        "specdenoise split --views '{params.views}' --test-fraction {params.test_fraction}"
        " --seed {params.seed} --out {output} > {log} 2>&1"
