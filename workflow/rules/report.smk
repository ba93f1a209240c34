# The report (paper 4.2, Table 1 and Table 2): every variant's measured rollouts beside the
# paper's reported rows, and figures; reports/ for the default profile, reports/<profile>/ else.

REPORTS = str(layout.report_dir(P))
REPORT_CODE = sorted(
    glob("mowm/report/*.py")
    + glob("mowm/report/*.yaml")
    + glob("mowm/report/templates/*.j2")
    + ["mowm/eval/results.py", "mowm/tracking.py"]
)


rule render_report:
    input:
        rollouts=expand(rules.rollout_policy.output[0], variant=VARIANTS),
        seen=expand(rules.rollout_policy_seen.output[0], variant=VARIANTS),
        tasks=expand(rules.eval_tasks.output[0], variant=VARIANTS),
        policies=expand(f"{POLICY}/{{variant}}", variant=VARIANTS),
        pixel_viz=PIXEL_VIZ,
        latent_decoder=LATENT_DECODER,
        code=REPORT_CODE,
    output:
        table1=report(f"{REPORTS}/table1.md", category="Tables", labels={"table": "1"}),
        table2=report(f"{REPORTS}/table2.md", category="Tables", labels={"table": "2"}),
        index=f"{REPORTS}/index.md",
        summary=f"{REPORTS}/summary.json",
        figures=report(
            directory(f"{REPORTS}/figures"),
            patterns=["{name}.png"],
            category="Figures",
            labels={"figure": "{name}"},
        ),
    params:
        params=PARAMS,
        values=param_values("render_report"),
    log:
        f"logs/render_report/{PROFILE}.log",
    benchmark:
        f"benchmarks/render_report/{PROFILE}.tsv"
    conda:
        "../envs/mowm.yaml"
    threads: 1
    shell:
        "mowm render-report {params.params} > {log} 2>&1"
