"""Grammar induction of thesis Sec. 2.4.4: DMP features, PCA, k-means, CFG induction."""
import numpy as np
import pytest

from manip_learning_ros.demonstration.grammar_induction import (PCA, dmp_features, induce_grammar, kmeans,
                                                  label_primitives)
from manip_learning_ros.demonstration.hand_skill import learn_skill
from test_segmentation import synthetic   # test/ is on sys.path under pytest's default import mode

C = ['Chop1', 'Chop2']


def test_chop_grammar_of_the_thesis():
    seqs = [['Reach'] + C * 4 + ['Withdraw'], ['Reach'] + C * 3 + ['Withdraw']]
    g = induce_grammar(seqs)
    assert str(g) == 'S -> Reach X Withdraw\nX -> Chop1 Chop2 X | Chop1 Chop2'
    assert all(g.accepts(s) for s in seqs)
    assert g.accepts(['Reach'] + C * 9 + ['Withdraw'])          # generalises to more strokes
    assert not g.accepts(['Reach', 'Chop2', 'Chop1', 'Withdraw'])
    assert not g.accepts(['Reach', 'Withdraw'])
    rng = np.random.default_rng(1)
    for _ in range(20):
        assert g.accepts(g.sample(rng))


def test_other_structures():
    assert str(induce_grammar([['Reach', 'Place1', 'Withdraw']] * 2)) == 'S -> Reach Place1 Withdraw'
    g = induce_grammar([['Reach'] + C * 2 + ['Chop1', 'Withdraw'], ['Reach'] + C * 3 + ['Chop1', 'Withdraw']])
    assert str(g) == 'S -> Reach X Chop1 Withdraw\nX -> Chop1 Chop2 X | Chop1 Chop2'
    g = induce_grammar([list('abcabcd'), list('abcd')])
    assert str(g) == 'S -> X d\nX -> a b c X | a b c'
    g = induce_grammar([list('xyz'), list('uv')])          # nothing repeats: one alternative each
    assert str(g) == 'S -> x y z | u v'
    with pytest.raises(ValueError):
        induce_grammar([])
    with pytest.raises(ValueError):
        induce_grammar([['S', 'a']])


def test_pca_and_kmeans():
    rng = np.random.default_rng(0)
    x = np.vstack([rng.normal(0, 0.1, (20, 5)) + [3, 0, 0, 0, 0], rng.normal(0, 0.1, (20, 5))])
    pca = PCA.fit(x, 2)
    assert pca.explained_variance_ratio[0] > 0.9
    z = pca.transform(x)
    labels, centres, inertia = kmeans(z, 2, n_restarts=5, seed=3)
    assert len(set(labels[:20])) == 1 and len(set(labels[20:])) == 1 and labels[0] != labels[20]
    assert inertia < 20 * 0.1
    with pytest.raises(ValueError):
        kmeans(z, 50)


def test_labels_and_grammar_from_learned_chop_dmps():
    skills = [learn_skill(*synthetic('chop', n_strokes=n, seed=n)[:3], name='chop') for n in (4, 3)]
    feats = dmp_features(skills[0].dmps)
    assert feats.shape == (len(skills[0].dmps), 93)
    lab = label_primitives([s.dmps for s in skills], task='Chop')
    for seq, skill in zip(lab.sequences, skills):
        assert seq[0] == 'Reach' and seq[-1] == 'Withdraw'
        mani = seq[1:-1]
        assert len(mani) == skill.n_keys + 1
    assert lab.sequences[0][1:9] == C * 4     # up / down strokes alternate
    assert lab.points.shape == (sum(len(s.dmps) for s in skills), 2)
    g = induce_grammar(lab.sequences)
    assert all(g.accepts(s) for s in lab.sequences)
    assert 'X -> Chop1 Chop2 X | Chop1 Chop2' in str(g)
