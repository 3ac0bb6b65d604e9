# `evpipe --help`: what evpipe is, its modes, config groups and sibling commands.
app_name: evpipe

header: |
  evpipe: preliminary design of electric vehicles. Compose a vehicle from YAML, simulate it over
  driving cycles and performance tests, optimise its design (NSGA-II), store every evaluated
  design in a SQL database and write Pareto reports with decision-rule picks.

  Usage: evpipe [+experiment=NAME] [group=option ...] [key=value ...]
         evpipe -m key=a,b ...        a multirun sweep (one job per combination)

  Modes (mode=...):
    simulate   evaluate design.points (default; +experiment=paper_default)
    optimize   run the study of `problem` with `optimizer` (+experiment=nedc_pareto)
    calibrate  fit unspecified parameters to targets (+experiment=paper_calibration)
    reproduce  compare with the paper, number by number (+experiment=paper_reproduction)
    robustness re-evaluate the picks of study=<run_id|latest> under robustness=<option>
    verify     re-simulate the picks of study=<run_id|latest> with verification=abc
    sensitivity Sobol'/Morris indices of sensitivity=<option> (+experiment=paper_sensitivity)

  Commands:
    evpipe-query "SELECT ..."     read-only SQL over every stored design (--format csv|json|markdown)
    evpipe-report run=latest      write a run's report (out=DIR, db=URL, sweep=latest,
                                  compare=RUN,RUN)
    evpipe-export design_id=N     write stored design N as the option design=design_N
    evpipe-vehicles list          real cars shipped or imported from FASTSim 3 (import FILE|NAME)

footer: |
  Examples:
    evpipe +experiment=nedc_pareto optimizer.pop_size=40 optimizer.n_gen=20 seed=1
    evpipe +experiment=paper_default scenario=wltc3b motor=pmsm_phasor
    evpipe --cfg job +experiment=nedc_pareto        print the composed config and exit
    eval "$$(evpipe --shell-completion install=bash)"   tab completion of groups and keys

  Hydra's own options: evpipe --hydra-help

template: |
  ${hydra.help.header}
  == Configuration groups (group=option) ==
  $APP_CONFIG_GROUPS

  ${hydra.help.footer}
