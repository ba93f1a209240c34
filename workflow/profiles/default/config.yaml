# Execution profile of the default (2 CPU cores) machine:
#   snakemake --workflow-profile workflow/profiles/default all
# Parameters never go here: they live in params.yaml and workflow/params/*.yaml overlays.
cores: 2
printshellcmds: true
keep-going: false
rerun-incomplete: true
