# Train/test split by viewpoint.


rule split:
    output:
        f"{RESULTS}/split.json",
    log:
        f"{LOGS}/split.log",
    conda:
        "../../envs/render.yaml"
    params:
        views=json.dumps(
            {
                s: len(views_of(s))
                for s in SCENES
                if scene_config(s)["usage"] == "train_test"
            }
        ),
        test_fraction=config["split"]["test_fraction"],
        seed=config["seed"],
    shell:
        "specdenoise split --views '{params.views}' --test-fraction {params.test_fraction}"
        " --seed {params.seed} --out {output} > {log} 2>&1"
