# Reference values from R for the mixed model and the RM-ANOVA of study/analysis (driven by
# tools/r_goldens.py, which passes the dataset list and normalises the JSON it writes).
#
#   Rscript tools/r_goldens.R SPEC.json OUT.json
#
# Per dataset (a tidy CSV: subject, within factor, optional episode, dv):
#   - lme4::lmer(dv ~ within + (1 | subject) [+ (1 | subject:episode)], REML = TRUE), the model
#     study.analysis.mixed fits with statsmodels MixedLM (REML, treatment coding, the first level
#     as reference): fixed effects, their SEs, the variance components, the REML criterion and
#     every pairwise contrast a - b with its SE (from vcov);
#   - afex::aov_ez(id, dv, within, fun_aggregate = mean): the one-way RM-ANOVA on the subject
#     means, uncorrected and with the GG / HF corrections, Mauchly's test, ges and pes.
# A dataset with `r_data` is first written from an R package's data set (afex::obk.long).

suppressPackageStartupMessages({
  library(jsonlite)
  library(lme4)
  library(afex)
})

args <- commandArgs(trailingOnly = TRUE)
spec <- fromJSON(args[1], simplifyVector = FALSE)

export_r_data <- function(ds) {
  if (is.null(ds$r_data)) return(invisible(NULL))
  stopifnot(ds$r_data == "afex::obk.long")
  data("obk.long", package = "afex", envir = environment())
  d <- obk.long[, c("id", "phase", "hour", "value")]
  d$id <- as.character(d$id)
  d$phase <- as.character(d$phase)
  d$hour <- as.integer(as.character(d$hour))
  d <- d[order(as.integer(d$id), match(d$phase, c("pre", "post", "fup")), d$hour), ]
  write.csv(d, ds$file, row.names = FALSE, quote = FALSE)
}

read_dataset <- function(ds) {
  d <- read.csv(ds$file, colClasses = "character")
  out <- data.frame(
    subject = factor(d[[ds$subject]], levels = unique(d[[ds$subject]])),
    within = factor(d[[ds$within]], levels = unlist(ds$levels)),
    y = as.numeric(d[[ds$dv]])
  )
  if (!is.null(ds$episode)) {
    out$unit <- factor(paste(d[[ds$subject]], d[[ds$episode]], sep = ":"))
  }
  stopifnot(!anyNA(out$within), !anyNA(out$y))
  out
}

mixed <- function(d, has_episode) {
  form <- if (has_episode) y ~ within + (1 | subject) + (1 | unit) else y ~ within + (1 | subject)
  ctrl <- lmerControl(optimizer = "nloptwrap",
                      optCtrl = list(xtol_abs = 1e-12, ftol_abs = 1e-14, maxeval = 100000),
                      check.conv.singular = "ignore")
  fit <- lme4::lmer(form, data = d, REML = TRUE, control = ctrl)  # not lmerTest's, which afex attaches
  beta <- fixef(fit)
  v <- as.matrix(vcov(fit))
  vc <- as.data.frame(VarCorr(fit))
  variance <- function(grp) { x <- vc$vcov[vc$grp == grp]; if (length(x)) x else NULL }
  lev <- levels(d$within)
  k <- length(lev)
  pairs <- list()
  for (i in seq_len(k - 1)) for (j in (i + 1):k) {
    l <- numeric(length(beta))
    if (i > 1) l[i] <- l[i] + 1
    if (j > 1) l[j] <- l[j] - 1
    pairs[[length(pairs) + 1]] <- list(a = lev[i], b = lev[j], estimate = sum(l * beta),
                                       se = sqrt(as.numeric(t(l) %*% v %*% l)))
  }
  list(fixed = list(terms = c("(Intercept)", lev[-1]), estimate = unname(beta),
                    se = unname(sqrt(diag(v)))),
       var_subject = variance("subject"), var_episode = variance("unit"),
       var_residual = variance("Residual"), reml_criterion = unname(REMLcrit(fit)),
       singular = isSingular(fit), n_obs = nrow(d), contrasts = pairs)
}

rm_anova <- function(d) {
  a <- suppressMessages(aov_ez(id = "subject", dv = "y", data = d, within = "within",
                               fun_aggregate = mean,
                               anova_table = list(correction = "none", es = c("ges", "pes"))))
  tab <- a$anova_table
  s <- summary(a)
  out <- list(F = tab[1, "F"], df1 = tab[1, "num Df"], df2 = tab[1, "den Df"], p = tab[1, "Pr(>F)"],
              mse = tab[1, "MSE"], ges = tab[1, "ges"], pes = tab[1, "pes"])
  if (length(levels(d$within)) > 2) {
    sph <- s$sphericity.tests
    adj <- s$pval.adjustments
    out$mauchly_w <- unname(sph[1, "Test statistic"])
    out$mauchly_p <- unname(sph[1, "p-value"])
    out$eps_gg <- unname(adj[1, "GG eps"])
    out$p_gg <- unname(adj[1, "Pr(>F[GG])"])
    out$eps_hf_uncapped <- unname(adj[1, "HF eps"])
    out$p_hf <- unname(adj[1, "Pr(>F[HF])"])
  }
  out
}

results <- list()
for (ds in spec$datasets) {
  export_r_data(ds)
  d <- read_dataset(ds)
  results[[ds$name]] <- list(mixed = mixed(d, !is.null(ds$episode)), rm_anova = rm_anova(d))
}
results$versions <- list(R = R.version.string,
                         lme4 = as.character(packageVersion("lme4")),
                         afex = as.character(packageVersion("afex")),
                         Matrix = as.character(packageVersion("Matrix")))
write_json(results, args[2], auto_unbox = TRUE, digits = NA, null = "null", pretty = TRUE)
