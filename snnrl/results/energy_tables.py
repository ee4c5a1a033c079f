"""The energy tables of REPORT.md and README's Results (design §9): the earlier accountings,
the like-for-like accountings of both actors, and the energy-aware spiking actor beside them."""

from snnrl.experiments import AGENTS, COMPARISONS, LEAN
from snnrl.results.energy import ACCOUNTING_WORDS, ratio_sentence
from snnrl.results.tables import ci


def energy_section(metrics):
    e = metrics.get("energy")
    if not e:
        return "No evaluation of the energy task by both compared agents in this run: no energy estimate.\n"
    t, b = (AGENTS[name] for name in (COMPARISONS[0].treatment, COMPARISONS[0].baseline))
    h, d = e[t.name], e[b.name]
    rates = ", ".join(f"{r:.3f}" for r in h["firing_rate"])
    return "\n".join([
        f"| per action (reach evaluation) | {t.label} (spiking actor) | {b.label} (deep actor) |",
        "|---|---|---|",
        f"| synaptic ops (accumulates) | {h['sops']:.0f} | – |",
        f"| neuron updates | {h['neuron_updates']:.0f} | – |",
        f"| multiply-accumulates | {h['readout_macs']:.0f} | {d['macs']:.0f} |",
        f"| energy, 45 nm CMOS (0.9 pJ/AC, 4.6 pJ/MAC) | {h['energy_45nm_J'] * 1e9:.2f} nJ | "
        f"{d['energy_45nm_J'] * 1e9:.2f} nJ |",
        f"| energy, Loihi (23.6 pJ/SOP, 81 pJ/neuron update) | {h['energy_loihi_J'] * 1e9:.2f} nJ | – |",
        "",
        f"Mean firing rate per layer, input first: {rates}. Ratio {t.short} / {b.short} on the 45 nm "
        f"figures: {e['ratio_45nm']:.3f}.", "", *accounting_text(e.get("accounting"), (t.name, b.name))])


def accounting_text(a, names):
    """The three accountings of snnrl.results.energy.sram_table, keyed by `names` (the
    spiking and the deep agent's), and its verdict."""
    s, d = names
    if not a:
        return []
    names = {"arithmetic_45nm": "45 nm, arithmetic only", "arithmetic_sram_45nm": "45 nm, arithmetic + "
             "weight reads from SRAM", "loihi_vs_45nm_sram": "spiking on Loihi, deep at 45 nm with reads"}
    return ["| accounting, nJ per action | spiking actor | deep actor | ratio |", "|---|---|---|---|",
            *[f"| {words} | {a[k][f'{s}_J'] * 1e9:,.2f} | {a[k][f'{d}_J'] * 1e9:,.2f} | {a[k]['ratio']:.2f} |"
              for k, words in names.items()],
            "", "The 45 nm figures count arithmetic alone (Horowitz 2014); the SRAM row adds one 32-bit "
            "weight read per synaptic op or MAC from the smallest SRAM that holds the actor; Loihi's "
            "figures (Davies et al. 2018) are measured on the chip, memory and routing included. "
            + a["verdict"] + " These three are the earlier accountings, kept for comparison; the table "
            "\"Energy per action, like for like\" above counts both actors alike.", ""]


def like_for_like_section(metrics):
    """The like-for-like accountings of design §9 (energy.like_for_like) and one sentence each."""
    a = (metrics.get("energy") or {}).get("like_for_like")
    if not a:
        return []
    t, b = (AGENTS[n] for n in (COMPARISONS[0].treatment, COMPARISONS[0].baseline))
    s, d = t.name, b.name
    rows = [k for k in ACCOUNTING_WORDS if k in a]
    success = a["success"]
    lines = [f"**Energy per action, like for like (reach evaluation; design §9)**", "",
             f"| accounting, nJ per action | {t.label} (spiking actor) | {b.label} (deep actor) | ratio |",
             "|---|---|---|---|",
             *[f"| {ACCOUNTING_WORDS[k]} | {a[k][f'{s}_J'] * 1e9:,.2f} | {a[k][f'{d}_J'] * 1e9:,.2f} | "
               f"{a[k]['ratio']:.2f} |" for k in rows], "",
             f"Per action the spiking actor performs {a['sops']:,.0f} synaptic operations against the deep "
             f"actor's {a['effective_macs']:,.0f} effective multiply-accumulates (its zero activations skipped, "
             f"as a chip skips silent inputs; {a['dense_macs']:,.0f} dense): {a['sops_per_effective_mac']:.2f}x. "
             "Both actors at the same 45 nm figures (Horowitz 2014): fp32 from the float actors' counts, "
             "8-bit from the actors evaluated in integers (the table above and the deep actors' 8-bit line); "
             "with memory, every weight and bias read (8-bit weights 8 to a 64-bit access) and every state or "
             "activation read and written, each from the smallest SRAM that holds it. The last row puts the "
             f"spiking actor on Loihi's measured figures (Davies et al. 2018; from the {a['loihi_from']} "
             "actors' spikes, bias axons included) against the deep actor on a microcontroller (MLPerf Tiny "
             "v0.5's reference, a Cortex-M4 running an int8 dense MLP: 416 µJ per inference of 264,192 MACs, "
             "scaled by the deep actor's dense MACs).", "",
             f"Reach success: {success[s]:.3f} (spiking actor), {success[d]:.3f} (deep actor). "
             + " ".join(ratio_sentence(a[k], (s, d), ACCOUNTING_WORDS[k]) for k in rows), ""]
    return lines


def energy_aware_section(metrics):
    """The energy-aware actors (experiments.LEAN) on the tasks declared `lean`: each one's
    success in float and at 8 bits, and the two against each other under each accounting,
    with one sentence per accounting and task."""
    lean = metrics.get("energy_aware")
    if not lean:
        return []
    t, b = (AGENTS[n] for n in (COMPARISONS[0].treatment, COMPARISONS[0].baseline))
    s, d = t.name, b.name
    same = lean.get("like_for_like", {})
    words = [k for k in ACCOUNTING_WORDS if any(k in e for e in same.values())]
    spiking, deep = LEAN.get(t.kind, {}), LEAN.get(b.kind, {})

    def size(changes):
        return "-".join(map(str, changes.get("actor_hidden", ())))
    penalty = spiking.get("ddpg", {}).get("spike_penalty", 0.0)
    lines = [f"**The energy-aware actors: spiking {size(spiking)} with spike penalty {penalty:g}, deep "
             f"{size(deep)} (design §9)**", "",
             f"| task | {t.short} float | {t.short} 8 bits | {b.short} float | {b.short} 8 bits | "
             "SOPs / effective MACs | " + " | ".join(f"{ACCOUNTING_WORDS[k]}, ratio" for k in words) + " |",
             "|" + "---|" * (6 + len(words))]

    def success(agent, task, width):
        x = lean.get(agent, {}).get(task, {}).get(width, {})
        return f"{x['success_mean']:.3f} {ci(x.get('success_ci'))}".strip() if "success_mean" in x else "–"
    tasks = list(dict.fromkeys(task for agent in (s, d) for task in lean.get(agent, {})))
    sentences = []
    for task in tasks:
        a = same.get(task)
        ops = f"{a['sops']:,.0f} / {a['effective_macs']:,.0f}" if a else "–"
        ratios = [f"{a[k]['ratio']:.2f}" if a and k in a else "–" for k in words]
        lines.append(f"| {task} | {success(s, task, 'float')} | {success(s, task, '8')} | "
                     f"{success(d, task, 'float')} | {success(d, task, '8')} | {ops} | " + " | ".join(ratios) + " |")
        if a:
            sentences.append(f"{task.capitalize()} ({a['success'][s]:.3f} spiking, {a['success'][d]:.3f} deep): "
                             + " ".join(ratio_sentence(a[k], (s, d), ACCOUNTING_WORDS[k]) for k in words if k in a))
    lines += ["", f"Trained beside the default on the same seeds, evaluated on the same environments and "
              f"trials, and at 8 bits as the table \"At the chip's precision\" quantises: {t.label} with "
              f"{size(spiking)} layers and the spike penalty on its hidden layers' synaptic operations "
              f"(back-propagated through STBP), {b.label} with {size(deep)} layers, the other settings the "
              "default's: the cheapest sizes of each kind that solved reach and transfer on tuning seeds "
              "(docs/energy.md). The ratios are spiking / deep, counted as the like-for-like table counts.",
              "", *[x for sentence in sentences for x in (sentence, "")]]
    return lines
