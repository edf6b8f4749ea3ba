//! The connection graph: algebraic loops (cycles through direct feedthrough) and the
//! Gauss-Seidel order (topological, components of a cycle in SSD order).
use crate::model_description::{ScalarVariable, VarType};
use crate::system::System;
use std::collections::HashMap;

/// Finds the algebraic loops and the Gauss-Seidel order, with a warning or note for each.
pub(crate) fn analyse(system: &mut System) {
    system.algebraic_loops = find_algebraic_loops(system);
    for l in &system.algebraic_loops {
        system.warnings.push(format!(
            "algebraic loop (direct feedthrough around a cycle): {}; co-simulation breaks it with a one-step delay and initialization may not converge",
            l.join(" -> ")
        ));
    }
    let (order, cycles) = gauss_seidel_order(system);
    for cycle in cycles {
        let names: Vec<&str> = cycle
            .iter()
            .map(|&i| system.components[i].name.as_str())
            .collect();
        system.gauss_seidel_cycles.push(format!(
            "components {} form a cycle: Gauss-Seidel steps them in that order, the first uses the others' outputs from the previous step",
            names.join(", ")
        ));
    }
    system.gauss_seidel_order = order;
}

/// Tarjan's strongly connected components of a graph given as adjacency lists.
fn strongly_connected(adjacency: &[Vec<usize>]) -> Vec<Vec<usize>> {
    struct State<'a> {
        adjacency: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(s: &mut State, v: usize) {
        s.index[v] = Some(s.next);
        s.low[v] = s.next;
        s.next += 1;
        s.stack.push(v);
        s.on_stack[v] = true;
        for &w in &s.adjacency[v] {
            match s.index[w] {
                None => {
                    visit(s, w);
                    s.low[v] = s.low[v].min(s.low[w]);
                }
                Some(iw) if s.on_stack[w] => s.low[v] = s.low[v].min(iw),
                _ => {}
            }
        }
        if Some(s.low[v]) == s.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack[w] = false;
                scc.push(w);
                if w == v {
                    break;
                }
            }
            scc.sort_unstable();
            s.out.push(scc);
        }
    }
    let n = adjacency.len();
    let mut s = State {
        adjacency,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if s.index[v].is_none() {
            visit(&mut s, v);
        }
    }
    // Tarjan emits components in reverse topological order.
    s.out.reverse();
    s.out
}

/// Cycles through connections and direct feedthrough (ModelStructure dependencies).
fn find_algebraic_loops(system: &System) -> Vec<Vec<String>> {
    let mut nodes: HashMap<(usize, u32, VarType), usize> = HashMap::new();
    let mut names: Vec<String> = Vec::new();
    let mut node = |c: usize, v: &ScalarVariable, nodes: &mut HashMap<_, _>| -> usize {
        *nodes
            .entry((c, v.value_reference, v.var_type))
            .or_insert_with(|| {
                names.push(format!("{}.{}", system.components[c].name, v.name));
                names.len() - 1
            })
    };
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for l in &system.links {
        let a = node(l.from_component, &l.from, &mut nodes);
        let b = node(l.to_component, &l.to, &mut nodes);
        edges.push((a, b));
    }
    // Inside each component: a connected input feeds a connected output it directly affects.
    for l_in in &system.links {
        for l_out in &system.links {
            if l_out.from_component != l_in.to_component {
                continue;
            }
            let model = system.components[l_in.to_component].model();
            if model.output_depends_on(&l_out.from, &l_in.to) {
                let a = node(l_in.to_component, &l_in.to, &mut nodes);
                let b = node(l_out.from_component, &l_out.from, &mut nodes);
                edges.push((a, b));
            }
        }
    }
    let mut adjacency = vec![Vec::new(); names.len()];
    for (a, b) in edges {
        if !adjacency[a].contains(&b) {
            adjacency[a].push(b);
        }
    }
    strongly_connected(&adjacency)
        .into_iter()
        .filter(|scc| scc.len() > 1)
        .map(|scc| {
            // Walk the cycle from its first node so the message reads as a chain.
            let mut chain = vec![scc[0]];
            let mut current = scc[0];
            loop {
                let next = adjacency[current]
                    .iter()
                    .copied()
                    .find(|n| scc.contains(n) && !chain.contains(n));
                match next {
                    Some(n) => {
                        chain.push(n);
                        current = n;
                    }
                    None => break,
                }
            }
            chain.push(scc[0]);
            chain.into_iter().map(|i| names[i].clone()).collect()
        })
        .collect()
}

/// Topological order of components along connections; components in a cycle keep their SSD
/// order within it. Returns the order and the cycles.
fn gauss_seidel_order(system: &System) -> (Vec<usize>, Vec<Vec<usize>>) {
    let n = system.components.len();
    let mut adjacency = vec![Vec::new(); n];
    for l in &system.links {
        if l.from_component != l.to_component
            && !adjacency[l.from_component].contains(&l.to_component)
        {
            adjacency[l.from_component].push(l.to_component);
        }
    }
    for a in &mut adjacency {
        a.sort_unstable();
    }
    let sccs = strongly_connected(&adjacency);
    let mut scc_of = vec![0; n];
    for (i, scc) in sccs.iter().enumerate() {
        for &c in scc {
            scc_of[c] = i;
        }
    }
    // Kahn's algorithm on the condensation, taking the SCC that appears first in the SSD.
    let mut indegree = vec![0usize; sccs.len()];
    let mut successors = vec![Vec::new(); sccs.len()];
    for (a, targets) in adjacency.iter().enumerate() {
        for &b in targets {
            let (sa, sb) = (scc_of[a], scc_of[b]);
            if sa != sb && !successors[sa].contains(&sb) {
                successors[sa].push(sb);
                indegree[sb] += 1;
            }
        }
    }
    let mut ready: std::collections::BinaryHeap<std::cmp::Reverse<(usize, usize)>> = (0..sccs
        .len())
        .filter(|&s| indegree[s] == 0)
        .map(|s| std::cmp::Reverse((sccs[s][0], s)))
        .collect();
    let mut order = Vec::with_capacity(n);
    while let Some(std::cmp::Reverse((_, s))) = ready.pop() {
        order.extend_from_slice(&sccs[s]);
        for &t in &successors[s] {
            indegree[t] -= 1;
            if indegree[t] == 0 {
                ready.push(std::cmp::Reverse((sccs[t][0], t)));
            }
        }
    }
    let cycles = sccs.into_iter().filter(|s| s.len() > 1).collect();
    (order, cycles)
}
