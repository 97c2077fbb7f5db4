// One ns-3 LR-WPAN (IEEE 802.15.4) experiment: nodes at fixed positions on a single
// SingleModelSpectrumChannel, unslotted CSMA-CA with acknowledged unicast, data flows forwarded
// hop by hop along fixed routes by a small relay application, and periodic broadcasts.
//
// Compiled at run time by cppyy from bench/ns3_reference.py (docs/ns3-reference.md); it does not
// depend on commsnav. Everything a run measures is returned in a RunResult.

#include "ns3/core-module.h"
#include "ns3/lr-wpan-module.h"
#include "ns3/mobility-module.h"
#include "ns3/propagation-module.h"
#include "ns3/spectrum-module.h"

#include <cstdio>
#include <vector>

namespace cnref
{

using namespace ns3;
using namespace ns3::lrwpan;

// ---- A work-around for a crash in ns-3.44's LrWpanPhy (docs/ns3-reference.md, "Limits").
// When the MAC forces TX_ON (to send an acknowledgement) while the PHY is locked onto a frame,
// the PHY marks that reception cancelled and starts the 12-symbol turnaround. If the cancelled
// frame ends before the turnaround does, EndRx clears the current frame but leaves the state at
// BUSY_RX ("the state was already changed"), and the next frame to arrive in the rest of the
// turnaround makes StartRx -> CheckInterference dereference the cleared frame (NS_ASSERT,
// abort). The PhyRxDrop trace fires in exactly that branch just before the frame is cleared;
// there we put the state to RX_ON, the state the code expects, in which frames that arrive during
// the turnaround are dropped and counted as interference. The private members are reached through
// the explicit-instantiation access rule of C++ ([temp.spec]: access is not checked there).
template <typename Tag, typename Tag::type M>
struct Reach
{
    friend typename Tag::type get(Tag)
    {
        return M;
    }
};

struct PhyState
{
    typedef TracedValue<PhyEnumeration> LrWpanPhy::*type;
    friend type get(PhyState);
};

struct PhyRxCanceled
{
    typedef bool LrWpanPhy::*type;
    friend type get(PhyRxCanceled);
};

struct PhyCurrentRx
{
    typedef std::pair<Ptr<LrWpanSpectrumSignalParameters>, bool> LrWpanPhy::*type;
    friend type get(PhyCurrentRx);
};

template struct Reach<PhyState, &LrWpanPhy::m_trxState>;
template struct Reach<PhyRxCanceled, &LrWpanPhy::m_isRxCanceled>;
template struct Reach<PhyCurrentRx, &LrWpanPhy::m_currentRxPacket>;

// True when it repaired the state (the dropped frame is the cancelled current reception).
inline bool RepairCancelledRx(LrWpanPhy* phy, Ptr<const Packet> dropped)
{
    const auto& current = phy->*get(PhyCurrentRx());
    if (!(phy->*get(PhyRxCanceled())) || !current.first ||
        PhyEnumeration(phy->*get(PhyState())) != IEEE_802_15_4_PHY_BUSY_RX ||
        current.first->packetBurst->GetPackets().front() != dropped)
    {
        return false;
    }
    phy->*get(PhyState()) = IEEE_802_15_4_PHY_RX_ON;
    return true;
}

// msduHandle values: who handed the frame to the MAC.
const uint8_t kHandleSource = 1;
const uint8_t kHandleRelay = 2;
const uint8_t kHandleBroadcast = 3;
const uint8_t kBroadcastTag = 255;

struct FlowSpec
{
    std::vector<int> route; // node indices, source .. destination
    double loadFps;         // frames per second offered; <= 0 means saturated
    int payloadBytes;
};

struct BroadcastSpec
{
    int node;
    int payloadBytes;
    double hz;
};

struct PropagationSpec
{
    double txPowerDbm;
    double refLossDb; // loss at d0
    double d0, d1, d2;
    double n0, n1, n2;
};

// Everything one seed measures. Per flow: frames generated inside the measurement window
// [warm, warm + measure), how many of those reached the destination before the run ended, and how
// many of them the source's MAC queue refused. Per node: MCPS-DATA.confirm statuses, PHY
// transmissions, duplicates, and the broadcasts heard.
struct RunResult
{
    std::vector<long> flowGenerated, flowDelivered, flowSourceOverflow, flowDuplicates;
    std::vector<double> flowMeanDelayS;
    std::vector<long> nodeConfirmSuccess, nodeChannelAccessFailure, nodeNoAck, nodeOverflow;
    std::vector<long> nodePhyTxData, nodePhyTxAck, nodePhyRxDrop;
    std::vector<long> bcastGenerated;   // per broadcast spec, inside the window
    std::vector<long> bcastHeard;       // per broadcast spec: receptions by all other nodes
    std::vector<long> bcastOverflow;    // per broadcast spec: refused by the MAC queue
    long phyRepairs{0};                 // RepairCancelledRx applied (whole run)
};

class Experiment;

struct NodeCtx
{
    Experiment* exp;
    int index;
};

class Experiment
{
  public:
    std::vector<std::vector<double>> positions;
    std::vector<FlowSpec> flows;
    std::vector<BroadcastSpec> broadcasts;
    PropagationSpec prop;
    uint32_t queueFrames{16};
    double warm{2.0}, measure{30.0}, tail{5.0};

    std::vector<double> RxPowerMatrix()
    {
        Ptr<PropagationLossModel> loss = MakeLoss();
        size_t n = positions.size();
        std::vector<Ptr<ConstantPositionMobilityModel>> mob(n);
        for (size_t i = 0; i < n; ++i)
        {
            mob[i] = CreateObject<ConstantPositionMobilityModel>();
            mob[i]->SetPosition(Vector(positions[i][0], positions[i][1], 0.0));
        }
        std::vector<double> out(n * n, 0.0);
        for (size_t i = 0; i < n; ++i)
        {
            for (size_t j = 0; j < n; ++j)
            {
                out[i * n + j] = i == j ? 0.0 : loss->CalcRxPower(prop.txPowerDbm, mob[i], mob[j]);
            }
        }
        return out;
    }

    RunResult Run(uint32_t seed)
    {
        RngSeedManager::SetSeed(12345);
        RngSeedManager::SetRun(seed);
        Reset();
        Build();
        StartTraffic();
        Simulator::Stop(Seconds(warm + measure + tail));
        Simulator::Run();
        Finish();
        Simulator::Destroy();
        devs.clear();
        ctx.clear();
        return res;
    }

    // ---- callbacks (public so that the bound callbacks can reach them) ----
    void OnIndication(int node, McpsDataIndicationParams params, Ptr<Packet> p)
    {
        uint8_t buf[6] = {0, 0, 0, 0, 0, 0};
        p->CopyData(buf, 6);
        uint32_t seq = buf[1] | (buf[2] << 8) | (buf[3] << 16) | (uint32_t(buf[4]) << 24);
        if (buf[0] == kBroadcastTag)
        {
            int spec = buf[5];
            if (InWindow(bcastGenTime[spec], seq))
            {
                res.bcastHeard[spec]++;
            }
            return;
        }
        int f = buf[0];
        const FlowSpec& fl = flows[f];
        int hop = hopIndex[f][node];
        if (hop < 1)
        {
            return; // overheard by a node that is not on the route: not addressed to it
        }
        // Frames of one flow cross each link in order (one FIFO per node), so a sequence number
        // not above the last one seen here is a retransmission whose acknowledgement was lost.
        if (lastSeq[f][node] >= 0 && int64_t(seq) <= lastSeq[f][node])
        {
            res.flowDuplicates[f]++;
            return;
        }
        lastSeq[f][node] = seq;
        if (hop == int(fl.route.size()) - 1)
        {
            if (InWindow(genTime[f], seq))
            {
                res.flowDelivered[f]++;
                delaySum[f] += Simulator::Now().GetSeconds() - genTime[f][seq];
            }
            return;
        }
        Send(node, fl.route[hop + 1], p->Copy(), kHandleRelay);
    }

    void OnConfirm(int node, McpsDataConfirmParams params)
    {
        switch (NowInWindow() ? params.m_status : MacStatus::INVALID_PARAMETER)
        {
        case MacStatus::SUCCESS:
            res.nodeConfirmSuccess[node]++;
            break;
        case MacStatus::CHANNEL_ACCESS_FAILURE:
            res.nodeChannelAccessFailure[node]++;
            break;
        case MacStatus::NO_ACK:
            res.nodeNoAck[node]++;
            break;
        case MacStatus::TRANSACTION_OVERFLOW:
            res.nodeOverflow[node]++;
            break;
        default:
            break;
        }
        if (params.m_msduHandle == kHandleSource && params.m_status != MacStatus::TRANSACTION_OVERFLOW)
        {
            for (size_t f = 0; f < flows.size(); ++f)
            {
                if (flows[f].loadFps <= 0 && flows[f].route[0] == node)
                {
                    Simulator::ScheduleNow(&Experiment::Generate, this, int(f));
                }
            }
        }
    }

    void OnPhyTx(int node, Ptr<const Packet> p)
    {
        // An acknowledgement's PSDU is 5 bytes (frame control, sequence number, FCS).
        if (!NowInWindow())
        {
            return;
        }
        if (p->GetSize() <= 5)
        {
            res.nodePhyTxAck[node]++;
        }
        else
        {
            res.nodePhyTxData[node]++;
        }
    }

    void OnPhyRxDrop(int node, Ptr<const Packet> p)
    {
        if (RepairCancelledRx(PeekPointer(devs[node]->GetPhy()), p))
        {
            res.phyRepairs++;
        }
        if (NowInWindow())
        {
            res.nodePhyRxDrop[node]++;
        }
    }

    void Generate(int f)
    {
        const FlowSpec& fl = flows[f];
        uint32_t seq = genTime[f].size();
        double now = Simulator::Now().GetSeconds();
        genTime[f].push_back(now);
        bool inWin = now >= warm && now < warm + measure;
        if (inWin)
        {
            res.flowGenerated[f]++;
        }
        Ptr<Packet> p = MakeFrame(uint8_t(f), seq, 0, fl.payloadBytes);
        size_t before = res.nodeOverflow[fl.route[0]];
        Send(fl.route[0], fl.route[1], p, kHandleSource);
        if (res.nodeOverflow[fl.route[0]] != before && inWin)
        {
            res.flowSourceOverflow[f]++;
        }
        if (fl.loadFps > 0)
        {
            Simulator::Schedule(Seconds(1.0 / fl.loadFps), &Experiment::Generate, this, f);
        }
    }

    void Broadcast(int b)
    {
        const BroadcastSpec& bs = broadcasts[b];
        uint32_t seq = bcastGenTime[b].size();
        double now = Simulator::Now().GetSeconds();
        bcastGenTime[b].push_back(now);
        bool inWin = now >= warm && now < warm + measure;
        if (inWin)
        {
            res.bcastGenerated[b]++;
        }
        Ptr<Packet> p = MakeFrame(kBroadcastTag, seq, uint8_t(b), bs.payloadBytes);
        size_t before = res.nodeOverflow[bs.node];
        Send(bs.node, -1, p, kHandleBroadcast);
        if (res.nodeOverflow[bs.node] != before && inWin)
        {
            res.bcastOverflow[b]++;
        }
        Simulator::Schedule(Seconds(1.0 / bs.hz), &Experiment::Broadcast, this, b);
    }

  private:
    std::vector<Ptr<LrWpanNetDevice>> devs;
    std::vector<NodeCtx> ctx;
    std::vector<std::vector<int>> hopIndex;    // [flow][node] -> position on the route or -1
    std::vector<std::vector<int64_t>> lastSeq; // [flow][node]
    std::vector<std::vector<double>> genTime;  // [flow][seq]
    std::vector<std::vector<double>> bcastGenTime;
    std::vector<double> delaySum;
    RunResult res;

    bool NowInWindow() const
    {
        double now = Simulator::Now().GetSeconds();
        return now >= warm && now < warm + measure;
    }

    bool InWindow(const std::vector<double>& times, uint32_t seq) const
    {
        return seq < times.size() && times[seq] >= warm && times[seq] < warm + measure;
    }

    static Mac16Address Address(int node)
    {
        char s[6];
        std::snprintf(s, sizeof(s), "%02x:%02x", ((node + 1) >> 8) & 0xff, (node + 1) & 0xff);
        return Mac16Address(s);
    }

    static Ptr<Packet> MakeFrame(uint8_t tag, uint32_t seq, uint8_t extra, int payloadBytes)
    {
        std::vector<uint8_t> buf(payloadBytes, 0);
        buf[0] = tag;
        buf[1] = seq & 0xff;
        buf[2] = (seq >> 8) & 0xff;
        buf[3] = (seq >> 16) & 0xff;
        buf[4] = (seq >> 24) & 0xff;
        buf[5] = extra;
        return Create<Packet>(buf.data(), buf.size());
    }

    void Send(int node, int dst, Ptr<Packet> p, uint8_t handle)
    {
        McpsDataRequestParams params;
        params.m_srcAddrMode = SHORT_ADDR;
        params.m_dstAddrMode = SHORT_ADDR;
        params.m_dstPanId = 0;
        params.m_dstAddr = dst < 0 ? Mac16Address("ff:ff") : Address(dst);
        params.m_msduHandle = handle;
        params.m_txOptions = dst < 0 ? TX_OPTION_NONE : TX_OPTION_ACK;
        devs[node]->GetMac()->McpsDataRequest(params, p);
    }

    Ptr<PropagationLossModel> MakeLoss() const
    {
        Ptr<ThreeLogDistancePropagationLossModel> loss =
            CreateObject<ThreeLogDistancePropagationLossModel>();
        loss->SetAttribute("Distance0", DoubleValue(prop.d0));
        loss->SetAttribute("Distance1", DoubleValue(prop.d1));
        loss->SetAttribute("Distance2", DoubleValue(prop.d2));
        loss->SetAttribute("Exponent0", DoubleValue(prop.n0));
        loss->SetAttribute("Exponent1", DoubleValue(prop.n1));
        loss->SetAttribute("Exponent2", DoubleValue(prop.n2));
        loss->SetAttribute("ReferenceLoss", DoubleValue(prop.refLossDb));
        return loss;
    }

    void Reset()
    {
        size_t n = positions.size(), nf = flows.size(), nb = broadcasts.size();
        res = RunResult();
        res.flowGenerated.assign(nf, 0);
        res.flowDelivered.assign(nf, 0);
        res.flowSourceOverflow.assign(nf, 0);
        res.flowDuplicates.assign(nf, 0);
        res.flowMeanDelayS.assign(nf, 0.0);
        for (auto* v : {&res.nodeConfirmSuccess, &res.nodeChannelAccessFailure, &res.nodeNoAck,
                        &res.nodeOverflow, &res.nodePhyTxData, &res.nodePhyTxAck,
                        &res.nodePhyRxDrop})
        {
            v->assign(n, 0);
        }
        res.bcastGenerated.assign(nb, 0);
        res.bcastHeard.assign(nb, 0);
        res.bcastOverflow.assign(nb, 0);
        hopIndex.assign(nf, std::vector<int>(n, -1));
        lastSeq.assign(nf, std::vector<int64_t>(n, -1));
        genTime.assign(nf, {});
        bcastGenTime.assign(nb, {});
        delaySum.assign(nf, 0.0);
        for (size_t f = 0; f < nf; ++f)
        {
            for (size_t h = 0; h < flows[f].route.size(); ++h)
            {
                hopIndex[f][flows[f].route[h]] = int(h);
            }
        }
    }

    void Build()
    {
        size_t n = positions.size();
        Ptr<SingleModelSpectrumChannel> channel = CreateObject<SingleModelSpectrumChannel>();
        channel->AddPropagationLossModel(MakeLoss());
        channel->SetPropagationDelayModel(CreateObject<ConstantSpeedPropagationDelayModel>());
        ctx.resize(n);
        for (size_t i = 0; i < n; ++i)
        {
            Ptr<Node> node = CreateObject<Node>();
            Ptr<ConstantPositionMobilityModel> mob = CreateObject<ConstantPositionMobilityModel>();
            mob->SetPosition(Vector(positions[i][0], positions[i][1], 0.0));
            node->AggregateObject(mob);
            Ptr<LrWpanNetDevice> dev = CreateObject<LrWpanNetDevice>();
            dev->SetChannel(channel);
            node->AddDevice(dev);
            dev->GetPhy()->SetMobility(mob);
            dev->GetPhy()->SetErrorModel(CreateObject<LrWpanErrorModel>());
            Ptr<LrWpanMac> mac = dev->GetMac();
            mac->SetShortAddress(Address(int(i)));
            mac->SetPanId(0);
            mac->SetTxQMaxSize(queueFrames);
            mac->SetMacMaxFrameRetries(3);
            Ptr<LrWpanCsmaCa> csma = dev->GetCsmaCa();
            csma->SetUnSlottedCsmaCa();
            csma->SetMacMinBE(3);
            csma->SetMacMaxBE(5);
            csma->SetMacMaxCSMABackoffs(4);
            // Fixed random streams per device, so that a layout's runs do not depend on what
            // ran before them in the same process (ns-3 numbers unassigned streams globally).
            dev->AssignStreams(int64_t(100 * i));
            ctx[i] = NodeCtx{this, int(i)};
            devs.push_back(dev);
        }
        for (size_t i = 0; i < n; ++i)
        {
            Ptr<LrWpanMac> mac = devs[i]->GetMac();
            mac->SetMcpsDataIndicationCallback(MakeBoundCallback(&IndicationThunk, &ctx[i]));
            mac->SetMcpsDataConfirmCallback(MakeBoundCallback(&ConfirmThunk, &ctx[i]));
            devs[i]->GetPhy()->TraceConnectWithoutContext("PhyTxBegin",
                                                          MakeBoundCallback(&PhyTxThunk, &ctx[i]));
            devs[i]->GetPhy()->TraceConnectWithoutContext(
                "PhyRxDrop",
                MakeBoundCallback(&PhyRxDropThunk, &ctx[i]));
        }
    }

    void StartTraffic()
    {
        Ptr<UniformRandomVariable> u = CreateObject<UniformRandomVariable>();
        u->SetStream(100000);
        for (size_t f = 0; f < flows.size(); ++f)
        {
            double period = flows[f].loadFps > 0 ? 1.0 / flows[f].loadFps : 0.01;
            Simulator::Schedule(Seconds(0.05 + u->GetValue(0.0, period)), &Experiment::Generate,
                                this, int(f));
        }
        for (size_t b = 0; b < broadcasts.size(); ++b)
        {
            Simulator::Schedule(Seconds(0.05 + u->GetValue(0.0, 1.0 / broadcasts[b].hz)),
                                &Experiment::Broadcast, this, int(b));
        }
    }

    void Finish()
    {
        for (size_t f = 0; f < flows.size(); ++f)
        {
            res.flowMeanDelayS[f] =
                res.flowDelivered[f] > 0 ? delaySum[f] / double(res.flowDelivered[f]) : 0.0;
        }
    }

    static void IndicationThunk(NodeCtx* c, McpsDataIndicationParams params, Ptr<Packet> p)
    {
        c->exp->OnIndication(c->index, params, p);
    }

    static void ConfirmThunk(NodeCtx* c, McpsDataConfirmParams params)
    {
        c->exp->OnConfirm(c->index, params);
    }

    static void PhyTxThunk(NodeCtx* c, Ptr<const Packet> p)
    {
        c->exp->OnPhyTx(c->index, p);
    }

    static void PhyRxDropThunk(NodeCtx* c, Ptr<const Packet> p)
    {
        c->exp->OnPhyRxDrop(c->index, p);
    }
};

} // namespace cnref
